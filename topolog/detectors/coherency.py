"""The coherency step of bubble-space place detection: temporal windows of incoherent frames.

Rules (after the bubble-space "place detection with reliability checks" method):

* An incoherent frame opens a window ``[s, e]`` with ``s = e =`` its index.
* While a window is open, each new incoherent frame ``k`` with ``k - e <= tau_n`` extends it (``e =
k``).
  When a frame ``k`` with ``k - e > tau_n`` arrives the window closes (and if ``k`` is incoherent it
  opens the next window); the end of the stream also closes it.
* A closed window with ``e - s >= tau_w`` is a *transition region*: all its frames leave the
places, and the
  places before and after it are different places. A shorter window is noise: only its incoherent
  frames are ignored, and the place continues across it.
* Plenitude: a place with fewer than ``tau_p`` frames is dropped.

:class:`CoherencyWindows` applies the rules online (constant memory: at most ``tau_w + tau_n +
tau_p`` frames are held while undecided); :func:`coherency_places` runs it over a whole sequence.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from topolog.detectors.events import Event, Ignored, PlaceStarted, Transition
from topolog.errors import DetectorError

#: Reason given in :class:`Ignored` for an incoherent frame of a window too short to be a
# transition.
REASON_INCOHERENT = "incoherent"
#: Reason given in :class:`Ignored` for a frame of a place dropped by the plenitude rule.
REASON_PLENITUDE = "plenitude"


def _check_int(name: str, value: int, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise DetectorError(f"{name} must be an integer >= {minimum}, got {value!r}")


class CoherencyWindows:
    """Online temporal-window rule over a stream of (in)coherent frames.

    Parameters
    ----------
    tau_n : int, default 5
        Largest gap, in frames, between two incoherent frames of one window.
    tau_w : int, default 3
        A closed window with ``e - s >= tau_w`` is a transition region.
    tau_p : int, default 1
        A place with fewer frames is dropped (plenitude).

    The defaults are the bubble-space paper's best ImageCLEF setting (tau_n = 5, tau_w = 3, tau_p =
    1).

    Notes
    -----
    Frames are fed with :meth:`update` in increasing index order; indices may skip (frames that a
    previous stage ignored, e.g. uninformative ones, are simply not fed and count only as index
    distance). Events: :class:`PlaceStarted` (index of a place's first frame, declared once the
    place has ``tau_p`` frames), :class:`Transition` (``start..end`` inclusive, declared when the
    window closes) and :class:`Ignored` (an incoherent frame of a noise window, or a frame of a
    dropped place).
    """

    def __init__(self, *, tau_n: int = 5, tau_w: int = 3, tau_p: int = 1) -> None:
        _check_int("tau_n", tau_n, 0)
        _check_int("tau_w", tau_w, 0)
        _check_int("tau_p", tau_p, 1)
        self.tau_n = tau_n
        self.tau_w = tau_w
        self.tau_p = tau_p
        self._last: int | None = None
        # Current place: number of frames settled into it; its frames are kept only until it reaches
        # tau_p frames (so a dropped place can report them), which bounds memory.
        self._place_count = 0
        self._place_started = False
        self._place_pending: list[tuple[int, int]] = []
        # Open window: [s, e], and the frames seen since s (index, log_time, incoherent), kept
        # while the
        # window's fate is open; once e - s >= tau_w it is a transition and frames up to e are
        # dropped.
        self._window: tuple[int, int] | None = None
        self._window_frames: list[tuple[int, int, bool]] = []
        self._window_start_time = 0
        self._window_end_time = 0

    @property
    def window(self) -> tuple[int, int] | None:
        """The open window ``(s, e)``, or None."""
        return self._window

    @property
    def settled(self) -> bool:
        """Whether no window is open and the current place is declared.

        A coherent frame then only counts into the place (``update`` returns nothing for it).
        """
        return self._window is None and self._place_started

    def count_coherent(self, last_index: int, count: int) -> None:
        """Feed ``count`` coherent frames at once, the last one of index ``last_index``.

        Only while :attr:`settled`: the same as ``update(i, False)`` for each of them, which returns
        nothing then (the whole-array bubble detector skips coherent runs this way).

        Parameters
        ----------
        last_index : int
            Frame index of the last of the frames, greater than the last index fed.
        count : int
            How many frames.

        Raises
        ------
        DetectorError
            Not :attr:`settled`, ``count < 1``, or ``last_index`` does not increase.
        """
        if not self.settled:
            raise DetectorError("count_coherent needs no open window and a declared place")
        if count < 1:
            raise DetectorError(f"count_coherent needs count >= 1, got {count}")
        if self._last is not None and last_index <= self._last:
            raise DetectorError(f"frame indices must increase: got {last_index} after {self._last}")
        self._last = last_index
        self._place_count += count

    def update(self, index: int, incoherent: bool, log_time: int = 0) -> list[Event]:
        """Feed one frame.

        Parameters
        ----------
        index : int
            Frame index, strictly greater than the previous one.
        incoherent : bool
            Whether the frame is incoherent with the previous (informative) frame.
        log_time : int
            Log time of the frame, ns (copied into the events).

        Returns
        -------
        list of Event
            Events decided by this frame.
        """
        if self._last is not None and index <= self._last:
            raise DetectorError(f"frame indices must increase: got {index} after {self._last}")
        self._last = index
        events: list[Event] = []
        if self._window is not None:
            s, e = self._window
            if index - e <= self.tau_n:
                if incoherent:
                    self._window = (s, index)
                    self._window_end_time = log_time
                self._window_frames.append((index, log_time, bool(incoherent)))
                if self._window[1] - s >= self.tau_w:
                    # Already a transition whatever comes next: forget the frames inside it.
                    e = self._window[1]
                    self._window_frames = [f for f in self._window_frames if f[0] > e]
                return events
            events.extend(self._close(index))
        if incoherent:
            self._window = (index, index)
            self._window_start_time = self._window_end_time = log_time
            self._window_frames = [(index, log_time, True)]
        else:
            events.extend(self._member(index, log_time, index))
        return events

    def finish(self) -> list[Event]:
        """Close an open window and the last place; returns the events this decides."""
        declared = (self._last + 1) if self._last is not None else 0
        events = self._close(declared) if self._window is not None else []
        events.extend(self._end_place(declared))
        return events

    # -- internals
    # -------------------------------------------------------------------------------------

    def _member(self, index: int, log_time: int, declared_at: int) -> list[Event]:
        """Settle one frame into the current place (starting a place if there is none)."""
        self._place_count += 1
        if self._place_started:
            return []
        self._place_pending.append((index, log_time))
        if self._place_count >= self.tau_p:
            first, first_time = self._place_pending[0]
            self._place_started = True
            self._place_pending = []
            return [PlaceStarted(first, first_time, {"declared_at": declared_at})]
        return []

    def _end_place(self, declared_at: int) -> list[Event]:
        """End the current place (a transition or the end of the stream); return its ignores.

        A place that never started (fewer than ``tau_p`` frames) has its frames ignored for
        plenitude.
        """
        events: list[Event] = []
        if not self._place_started:
            events = [Ignored(i, REASON_PLENITUDE) for i, _ in self._place_pending]
        self._place_count = 0
        self._place_started = False
        self._place_pending = []
        return events

    def _close(self, declared_at: int) -> list[Event]:
        assert self._window is not None
        s, e = self._window
        frames = self._window_frames
        self._window = None
        self._window_frames = []
        events: list[Event] = []
        if e - s >= self.tau_w:
            events.extend(self._end_place(declared_at))
            events.append(
                Transition(s, e, self._window_start_time, self._window_end_time, declared_at)
            )
            # Frames after e (all coherent, or they would have extended the window) open the next
            # place.
            for i, t, _ in frames:
                if i > e:
                    events.extend(self._member(i, t, declared_at))
        else:
            for i, t, inc in frames:
                if inc:
                    events.append(Ignored(i, REASON_INCOHERENT))
                else:
                    events.extend(self._member(i, t, declared_at))
        return events


class CoherencyResult(NamedTuple):
    """Result of :func:`coherency_places`.

    Attributes
    ----------
    places : list of list of int
        Each place's frame indices, in order (0-based).
    transitions : list of (int, int)
        Transition regions ``(s, e)``, inclusive.
    ignored : list of int
        Frames in no place and no transition: incoherent frames of noise windows, and frames of
        places dropped by the plenitude rule.
    """

    places: list[list[int]]
    transitions: list[tuple[int, int]]
    ignored: list[int]


def coherency_places(
    incoherent: Sequence[bool], tau_n: int, tau_w: int, tau_p: int = 1
) -> CoherencyResult:
    """Split a sequence of frames into places from per-frame incoherence flags.

    Parameters
    ----------
    incoherent : sequence of bool, length N
        ``incoherent[i]`` is True when frame ``i`` is incoherent with frame ``i - 1``.
    tau_n, tau_w, tau_p : int
        See :class:`CoherencyWindows`.

    Returns
    -------
    CoherencyResult
        ``(places, transitions, ignored)``.

    Examples
    --------
    >>> coherency_places([0, 0, 0, 1, 1, 1, 0, 0], tau_n=2, tau_w=2).places
    [[0, 1, 2], [6, 7]]
    """
    rule = CoherencyWindows(tau_n=tau_n, tau_w=tau_w, tau_p=tau_p)
    events: list[Event] = []
    for i, flag in enumerate(incoherent):
        events.extend(rule.update(i, bool(flag)))
    events.extend(rule.finish())
    transitions = [(ev.start, ev.end) for ev in events if isinstance(ev, Transition)]
    ignored = sorted(ev.index for ev in events if isinstance(ev, Ignored))
    starts = sorted(ev.index for ev in events if isinstance(ev, PlaceStarted))
    excluded = set(ignored)
    for s, e in transitions:
        excluded.update(range(s, e + 1))
    # A place runs from its first frame to the next place start or transition, minus excluded
    # frames.
    bounds = sorted(starts + [s for s, _ in transitions] + [len(incoherent)])
    places: list[list[int]] = []
    for start in starts:
        stop = next(b for b in bounds if b > start)
        places.append([i for i in range(start, stop) if i not in excluded])
    return CoherencyResult(places, transitions, ignored)

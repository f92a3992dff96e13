"""Parameters of a run: every stage's keyword arguments, from defaults, a TOML file and flags.

Each stage of the pipeline is a class whose keyword arguments carry the published defaults.
:class:`Parameters` reads those defaults from the constructors' signatures, so a run records every
value that was in force, including the ones nobody set, and a parameter file or flag can only name
parameters that exist. Where the pipeline runs a stage with another default than the published one,
:data:`PIPELINE_DEFAULTS` says so, with the reason; those two places are the only ones where a
default is written down.

A parameter file is TOML with one table per stage::

    [kalman]
    nu = 1.2

    [bubble_detector]
    tau_3 = 8.0

Flags use ``stage.name=value`` (``kalman.nu=1.2``) or just ``name=value`` when the name belongs to
one stage only.

Keywords that describe a stage's input rather than set it: ``kalman.bands`` and
``place.bands`` (the frequency band of each GIST value) and ``bubble_detector.feature_names``.
Their default is None and is recorded as ``null``; the pipeline passes the descriptors' own values
at construction (:mod:`topolog.pipeline.detection`), and a value set here replaces them. The GIST
reference scale of the mean-shift detector (``place.reference_scale``) is the one input
description recorded by value: it is what every change's size is judged against
(:data:`PIPELINE_DEFAULTS`).
"""

from __future__ import annotations

import collections.abc
import importlib
import inspect
import json
import math
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

from topolog.descriptors.gist import GIST_REFERENCE_SCALE
from topolog.errors import ParameterError

#: stage name -> "module:Class" whose keyword-only arguments are the stage's parameters.
STAGES: dict[str, str] = {
    "gist": "topolog.descriptors:PanoramicGist",
    "bubble": "topolog.descriptors:BubbleSpace",
    "normalizer": "topolog.detectors:CausalNormalizer",
    "kalman": "topolog.detectors:KalmanChangeDetector",
    "bubble_detector": "topolog.detectors:BubblePlaceDetector",
    "place": "topolog.detectors:MeanShiftPlaceDetector",
    "graph": "topolog.places.graph:PlaceGraphBuilder",
    "keyframe_graph": "topolog.places.keyframes:KeyframeGraphBuilder",
    "pipeline": "topolog.pipeline.options:PipelineOptions",
}


#: Where the pipeline's default differs from the constructor's (published) default, and why. Kalman
#: ``nu``: the paper's 0.35 is on its unstated descriptor scale; the pipeline feeds the detector log
#: + robust z-scored GIST. Kalman ``window``: the paper's 20 frames suits its 10 Hz drive; topolog
#: meets logs of a few frames per second and keyframe sequences, where a 10-frame window did better.
#: The pair (window 10, nu 0.45) was chosen on the real sequences with ``bench/accuracy/peers.py``:
#: mean F1 over the Pepper drive, Pepper map loop and rtabmap corridor 0.65 vs 0.49 for (20, 0.6),
#: and leave-one-out selection picks it in every fold (README, "Accuracy"). Bubble ``tau_3`` and
#: ``tau_w``: the detector compares distances relative to the recent median
#: (``distance_scale="relative"``), where the paper's 10 means "10x the usual change"; at a few
#: frames per second a doorway spans 2-4 frames, too few for the paper's tau_w = 3 (a window of at
#: least 4 frames). (tau_3 5, tau_w 1) did best over the sim fixtures and the real sequences
#: together (mean F1 on the three real ones 0.23 vs 0.11 for (10, 3); bubble space stays the weaker
#: method there: see README "Accuracy"). Mean-shift ``reference_scale``: the detector takes vectors
#: whatever made them and must be told their scale; the pipeline feeds it GIST, whose scale was
#: calibrated once across real recordings (:data:`topolog.descriptors.gist.GIST_REFERENCE_SCALE`).
#: It is a default here, not a value passed at construction like ``kalman.bands``, so that every
#: log records the 18 numbers its changes were judged against.
PIPELINE_DEFAULTS: dict[str, dict[str, Any]] = {
    "kalman": {"window": 10, "nu": 0.45},
    "bubble_detector": {"tau_3": 5.0, "tau_w": 1},
    "place": {"reference_scale": GIST_REFERENCE_SCALE},
}


#: Options that change how fast a run is, never what it computes (tested: pooled and in-thread runs
#: give bit-identical results; ``max_gap_s`` only moves real-time releases). They are left out of
#: the parameters recorded in the log and of the resume digest, so a batch worker may run
#: single-threaded and still write the same file.
EXECUTION_OPTIONS: dict[str, tuple[str, ...]] = {"pipeline": ("decode_workers", "max_gap_s")}


def _pipeline_defaults(stage: str) -> dict[str, Any]:
    return dict(PIPELINE_DEFAULTS.get(stage, {}))


def stage_class(stage: str) -> type:
    """Import and return the class behind a stage name."""
    module_name, _, class_name = STAGES[stage].partition(":")
    return getattr(importlib.import_module(module_name), class_name)  # type: ignore[no-any-return]


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return repr(value)


def stage_defaults(stage: str) -> dict[str, Any]:
    """Return the keyword parameters of a stage and the defaults the pipeline runs it with.

    The defaults are read from its constructor, with :data:`PIPELINE_DEFAULTS` over them.
    """
    signature = inspect.signature(stage_class(stage))
    defaults = {
        name: p.default
        for name, p in signature.parameters.items()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is not p.empty
    }
    defaults.update(_pipeline_defaults(stage))
    return defaults


def stage_types(stage: str) -> dict[str, Any]:
    """Return the declared type of each keyword parameter of a stage (from its annotations)."""
    cls = stage_class(stage)
    init = vars(cls).get("__init__")
    # a dataclass declares its fields on the class; any other stage on its __init__
    target = init if isinstance(init, types.FunctionType) and not is_dataclass(cls) else cls
    try:
        hints = typing.get_type_hints(target)
    except Exception:  # pragma: no cover - an annotation that cannot be evaluated: no checks
        return {}
    hints.pop("return", None)
    return hints


def _describe(hint: Any) -> str:
    """Name a type as the user reads it: ``int | None`` on every Python (3.10: Optional[int])."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " | ".join(_describe(arg) for arg in typing.get_args(hint))
    if hint is type(None):
        return "None"
    if typing.get_origin(hint) is None and hasattr(hint, "__name__"):
        return str(hint.__name__)
    return str(hint).replace("typing.", "").replace("collections.abc.", "")


def _matches(value: Any, hint: Any) -> bool:
    """Whether a parameter value (as TOML, JSON or a flag gives it) fits its declared type."""
    if hint is Any:
        return True
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is typing.Literal:
        return value in args
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_matches(v, args[0]) for v in value)
        return len(value) == len(args) and all(
            _matches(v, a) for v, a in zip(value, args, strict=True)
        )
    if origin in (list, collections.abc.Sequence):
        return isinstance(value, (list, tuple)) and all(_matches(v, args[0]) for v in value)
    if origin in (dict, collections.abc.Mapping):
        return isinstance(value, Mapping) and all(
            _matches(k, args[0]) and _matches(v, args[1]) for k, v in value.items()
        )
    return True  # a type this check does not know: the stage's constructor checks it


#: the largest magnitude any parameter takes: no setting means anything beyond (a duration of 31
#: years, a billion frames), and beyond it durations overflow the int64 nanoseconds they become
MAX_MAGNITUDE = 1e9


def _numbers(value: Any) -> Iterator[int | float]:
    """Every number in a parameter value (nested lists, tuples and tables included)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        yield value
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, Mapping):
        for v in value.values():
            yield from _numbers(v)


def _non_finite(value: Any) -> bool:
    return any(isinstance(v, float) and not math.isfinite(v) for v in _numbers(value))


def _too_large(value: Any) -> bool:
    return any(abs(v) > MAX_MAGNITUDE for v in _numbers(value))


def as_declared(value: Any, hint: Any) -> Any:
    """Return ``value`` in its declared type's form: an int given for a float becomes a float.

    TOML's ``window_s = 8`` and ``8.0`` and the flag ``window_s=8`` are one setting, and are
    recorded (and digested: a batch's resume) alike. ``value`` fits ``hint`` already.
    """
    if hint is None or hint is Any or isinstance(value, bool):
        return value
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        fits = [a for a in args if a is not type(None) and _matches(value, a)]
        return as_declared(value, fits[0]) if fits else value
    if hint is float and isinstance(value, int):
        return float(value)
    if isinstance(value, (list, tuple)) and origin in (tuple, list, collections.abc.Sequence):
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(args) != len(value):
                return value
            return type(value)(as_declared(v, a) for v, a in zip(value, args, strict=True))
        return type(value)(as_declared(v, args[0]) for v in value) if args else value
    return value


def check_value(stage: str, name: str, value: Any) -> None:
    """Refuse a value that does not fit the parameter's declared type, is not finite, or is huge.

    Raises
    ------
    ParameterError
        Naming the parameter, its declared type and the value given.
    """
    hint = stage_types(stage).get(name)
    if hint is not None and not _matches(value, hint):
        raise ParameterError(f"{stage}.{name} must be {_describe(hint)}, got {value!r}")
    if _non_finite(value):
        raise ParameterError(f"{stage}.{name} must be a finite number, got {value!r}")
    if _too_large(value):
        raise ParameterError(
            f"{stage}.{name} must be at most {MAX_MAGNITUDE:g} in magnitude, got {value!r}"
        )


def _coerce(text: str, default: Any, where: str) -> Any:
    """Parse a flag value to the type of the default (JSON for lists/dicts; scalars TOML-like)."""
    if isinstance(default, bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ParameterError(f"{where}: expected true or false, got {text!r}")
    try:
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, str) or default is None:
            try:
                value = json.loads(text)
            except json.JSONDecodeError:
                return text
            return value if not isinstance(value, (dict, list)) or default is None else text
        return json.loads(text)
    except (ValueError, json.JSONDecodeError):
        kind = type(default).__name__
        raise ParameterError(f"{where}: expected {kind}, got {text!r}") from None


@dataclass(frozen=True)
class Parameters:
    """The explicit (non-default) parameters of a run, per stage.

    Attributes
    ----------
    overrides : dict of str to dict
        ``{stage: {name: value}}``, only what differs from the constructors' defaults.
    """

    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    def kwargs(self, stage: str) -> dict[str, Any]:
        """Return the keyword arguments to build ``stage`` with.

        They are the pipeline's own defaults (:data:`PIPELINE_DEFAULTS`) and the overridden values;
        the constructor's defaults stand for the rest.
        """
        return {**_pipeline_defaults(stage), **self.overrides.get(stage, {})}

    def resolved(
        self, stages: list[str] | None = None, *, execution: bool = True
    ) -> dict[str, dict[str, Any]]:
        """Return every parameter of the given stages with the value in force, JSON-able.

        Parameters
        ----------
        stages : list of str, optional
            Stage names; all of :data:`STAGES` by default.
        execution : bool
            False leaves out :data:`EXECUTION_OPTIONS`.

        Returns
        -------
        dict of str to dict
            ``{stage: {name: value}}``, names sorted.
        """
        out: dict[str, dict[str, Any]] = {}
        for stage in stages or list(STAGES):
            values = stage_defaults(stage)
            values.update(self.overrides.get(stage, {}))
            if not execution:
                for name in EXECUTION_OPTIONS.get(stage, ()):
                    values.pop(name, None)
            out[stage] = {k: _jsonable(v) for k, v in sorted(values.items())}
        return out

    def with_values(self, values: Mapping[str, Mapping[str, Any]]) -> Parameters:
        """Return a copy with ``{stage: {name: value}}`` set (names and values checked).

        Raises
        ------
        ParameterError
            An unknown stage or parameter, or a value that does not fit the parameter's declared
            type or is not finite.
        """
        merged = {stage: dict(v) for stage, v in self.overrides.items()}
        for stage, items in values.items():
            if stage not in STAGES:
                raise ParameterError(
                    f"unknown parameter section [{stage}]; known: {', '.join(STAGES)}"
                )
            defaults = stage_defaults(stage)
            for name, value in items.items():
                if name not in defaults:
                    raise ParameterError(
                        f"unknown parameter {stage}.{name}; "
                        f"{stage} has: {', '.join(sorted(defaults))}"
                    )
                check_value(stage, name, value)
                merged.setdefault(stage, {})[name] = as_declared(value,
                                                                 stage_types(stage).get(name))
        return Parameters(merged)

    def validate(self) -> None:
        """Build every stage once with these parameters, so a bad value fails before any work.

        Raises
        ------
        ParameterError
            Naming the stage and what its constructor refused.
        """
        from topolog.errors import TopologError

        for stage in STAGES:
            try:
                stage_class(stage)(**self.kwargs(stage))
            except TopologError as error:
                raise ParameterError(f"[{stage}] {error.message}") from None
            except (TypeError, ValueError) as error:
                raise ParameterError(f"[{stage}] {error}") from None

    def with_flags(self, flags: list[str]) -> Parameters:
        """Return a copy with ``stage.name=value`` or ``name=value`` flags applied.

        Each value is parsed to the type of the parameter's default (JSON for lists and dicts).

        Raises
        ------
        ParameterError
            A flag without ``=``, a name that is unknown or belongs to several stages, or a value
            that does not parse or fit.
        """
        values: dict[str, dict[str, Any]] = {}
        for flag in flags:
            key, sep, text = flag.partition("=")
            if not sep:
                raise ParameterError(f"parameter {flag!r}: expected NAME=VALUE")
            stage, name = resolve_name(key.strip())
            values.setdefault(stage, {})[name] = _coerce(
                text.strip(), stage_defaults(stage)[name], key
            )
        return self.with_values(values)

    @classmethod
    def from_file(cls, path: str | Path) -> Parameters:
        """Read a TOML parameter file (one table per stage)."""
        from topolog.compat import tomllib

        try:
            with open(path, "rb") as handle:
                raw = handle.read()
            # a BOM (a Windows editor's) is no TOML statement
            data = tomllib.loads(raw.removeprefix(b"\xef\xbb\xbf").decode("utf-8"))
        except FileNotFoundError:
            raise ParameterError("parameter file not found", path) from None
        except IsADirectoryError:
            raise ParameterError("is a folder; --params takes a TOML file", path) from None
        except OSError as error:
            raise ParameterError(
                f"cannot read the parameter file ({error.strerror})", path
            ) from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
            raise ParameterError(f"not valid TOML: {error}", path) from None
        for stage, items in data.items():
            if not isinstance(items, dict):
                raise ParameterError(f"top-level key {stage!r} must be a [table]", path)
        try:
            params = cls().with_values(data)
            params.validate()  # (a value out of range is the file's too: it is named)
        except ParameterError as error:
            raise ParameterError(error.message, path) from None
        return params


def resolve_name(key: str) -> tuple[str, str]:
    """Resolve ``stage.name`` or a bare ``name`` that belongs to exactly one stage."""
    if "." in key:
        stage, _, name = key.partition(".")
        if stage not in STAGES:
            raise ParameterError(f"unknown parameter section {stage!r}; known: {', '.join(STAGES)}")
        if name not in stage_defaults(stage):
            raise ParameterError(f"unknown parameter {key}")
        return stage, name
    owners = [stage for stage in STAGES if key in stage_defaults(stage)]
    if not owners:
        raise ParameterError(f"unknown parameter {key!r}")
    if len(owners) > 1:
        choices = ", ".join(f"{stage}.{key}" for stage in owners)
        raise ParameterError(f"parameter {key!r} is ambiguous: use one of {choices}")
    return owners[0], key

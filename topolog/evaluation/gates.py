"""Gates: floors and ceilings on metrics that make ``topolog evaluate`` fail a build.

A gate names a metric of :class:`~topolog.evaluation.scores.Metrics` (the names ``evaluate --json``
prints) and a bound: ``--fail-under f1=0.8`` is a floor (it fails when a value is below 0.8),
``--fail-over false_positives=3`` a ceiling (it fails above 3). Every gate is checked on every
evaluated row, one row per log x camera x method; a value exactly at the bound passes. A metric that
does not apply to a row (``-`` in the table, ``null`` in the JSON: revisit accuracy of a method
whose graph the log does not store, the flagged-frame percentages of gist) is not checked there;
a gate that could be checked on no row at all fails, so a gate never passes without being
applied. A log without truth fails every gate unless ``allow_missing_truth`` (it is then skipped,
and listed).

The pooled rows of :meth:`~topolog.evaluation.suite.SuiteEvaluation.aggregate` are not gated: each
pooled figure is a ratio of sums or a weighted mean, so it lies between the rows' own values and
cannot fail a bound that every row meets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from topolog.errors import ParameterError
from topolog.evaluation.scores import Metrics

if TYPE_CHECKING:
    from topolog.evaluation.suite import SuiteEvaluation

#: what a gate can name: every field of Metrics except the margins (settings, not results)
GATE_METRICS: tuple[str, ...] = tuple(
    f.name for f in fields(Metrics) if f.name not in ("margin_frames", "margin_s")
)
#: gate kind -> (the option, what the bound is, the requirement's operator, the failure's operator)
_KINDS = {
    "under": ("--fail-under", "floor", ">=", "<"),
    "over": ("--fail-over", "ceiling", "<=", ">"),
}


@dataclass(frozen=True)
class Gate:
    """One bound on one metric.

    Attributes
    ----------
    metric : str
        One of :data:`GATE_METRICS`.
    bound : float
    kind : {"under", "over"}
        ``under``: a floor, failing when the value is below ``bound``; ``over``: a ceiling,
        failing when it is above.
    """

    metric: str
    bound: float
    kind: str = "under"

    @classmethod
    def parse(cls, text: str, kind: str = "under") -> Gate:
        """Read ``METRIC=VALUE``, as ``--fail-under`` / ``--fail-over`` take it.

        Parameters
        ----------
        text : str
            E.g. ``f1=0.8``.
        kind : {"under", "over"}

        Returns
        -------
        Gate

        Raises
        ------
        ParameterError
            Not ``NAME=VALUE``, an unknown metric (the message lists the known ones), or a value
            that is not a finite number.
        """
        option = _KINDS[kind][0]
        name, sep, value = text.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"{option} takes METRIC=VALUE (e.g. f1=0.8), got {text!r}")
        if name not in GATE_METRICS:
            raise ParameterError(
                f"{option}: unknown metric {name!r}; metrics (as evaluate --json names them): "
                f"{', '.join(GATE_METRICS)}"
            )
        try:
            bound = float(value)
        except ValueError:
            bound = math.nan
        if not math.isfinite(bound):
            raise ParameterError(f"{option} {name}: the bound must be a number, got {value!r}")
        return cls(name, bound, kind)

    @property
    def requirement(self) -> str:
        """Say what the gate asks for: ``f1 >= 0.8``."""
        return f"{self.metric} {_KINDS[self.kind][2]} {self.bound:g}"

    def fails(self, value: float) -> bool:
        """Whether ``value`` is on the wrong side of the bound (at the bound passes)."""
        return value < self.bound if self.kind == "under" else value > self.bound

    def to_dict(self) -> dict[str, Any]:
        """Return the gate as a JSON-ready dict."""
        return {"metric": self.metric, "op": _KINDS[self.kind][2], "bound": self.bound}


def parse_gates(fail_under: Sequence[str] = (), fail_over: Sequence[str] = ()) -> tuple[Gate, ...]:
    """Read the ``--fail-under`` and ``--fail-over`` flags, floors first.

    Parameters
    ----------
    fail_under, fail_over : sequence of str
        ``METRIC=VALUE`` each.

    Returns
    -------
    tuple of Gate

    Raises
    ------
    ParameterError
        A flag :meth:`Gate.parse` refuses, or a floor above a ceiling on one metric (no value
        could pass both: said before any work, not as a failed gate after it).
    """
    gates = tuple(Gate.parse(t, "under") for t in fail_under) + tuple(
        Gate.parse(t, "over") for t in fail_over
    )
    for floor in (g for g in gates if g.kind == "under"):
        for ceiling in (g for g in gates if g.kind == "over" and g.metric == floor.metric):
            if floor.bound > ceiling.bound:
                raise ParameterError(
                    f"--fail-under {floor.metric}={floor.bound:g} and --fail-over "
                    f"{ceiling.metric}={ceiling.bound:g} cannot both pass: no value is at least "
                    f"{floor.bound:g} and at most {ceiling.bound:g}"
                )
    return gates


def _shown(value: float, gate: Gate) -> str:
    """Show a value short, yet precise enough to be seen on its side of the bound."""
    text = f"{value:.4g}"
    return text if gate.fails(float(text)) == gate.fails(value) else repr(value)


@dataclass(frozen=True)
class GateFailure:
    """A row whose metric is on the wrong side of a gate's bound.

    Attributes
    ----------
    log : Path
    camera, method : str
    gate : Gate
    value : float
    """

    log: Path
    camera: str
    method: str
    gate: Gate
    value: float

    @property
    def where(self) -> str:
        """Name the row: ``LOG CAMERA METHOD``."""
        return f"{self.log} {self.camera} {self.method}"

    @property
    def message(self) -> str:
        """Say what failed: ``f1 = 0.5 < 0.8 (floor)``."""
        _, what, _, op = _KINDS[self.gate.kind]
        value = _shown(self.value, self.gate)
        return f"{self.gate.metric} = {value} {op} {self.gate.bound:g} ({what})"

    def to_dict(self) -> dict[str, Any]:
        """Return the failure as a JSON-ready dict."""
        return {
            "log": str(self.log),
            "camera": self.camera,
            "method": self.method,
            **self.gate.to_dict(),
            "value": self.value,
            "message": self.message,
        }


@dataclass(frozen=True)
class GateCheck:
    """How one gate went over every row.

    Attributes
    ----------
    gate : Gate
    checked : int
        Rows where the metric had a value.
    not_applicable : int
        Rows where it did not apply (None or NaN).
    """

    gate: Gate
    checked: int
    not_applicable: int

    def to_dict(self) -> dict[str, Any]:
        """Return the gate and its counts as a JSON-ready dict."""
        return {**self.gate.to_dict(), "checked": self.checked,
                "not_applicable": self.not_applicable}


@dataclass(frozen=True)
class GateReport:
    """The verdict of every gate on every evaluated row.

    Attributes
    ----------
    checks : tuple of GateCheck
        One per gate, in the order given.
    failures : tuple of GateFailure
    missing_truth : tuple of (Path, str)
        Logs without truth and why (where the truth was looked for); they fail the gates unless
        ``allow_missing_truth``.
    allow_missing_truth : bool
    method : str
        The method the rows were restricted to (``all``: every method).
    """

    checks: tuple[GateCheck, ...]
    failures: tuple[GateFailure, ...]
    missing_truth: tuple[tuple[Path, str], ...]
    allow_missing_truth: bool
    method: str = "all"

    @property
    def not_applied(self) -> tuple[Gate, ...]:
        """Gates that could be checked on no row (they fail)."""
        return tuple(c.gate for c in self.checks if c.checked == 0)

    @property
    def passed(self) -> bool:
        """True when no row failed, every gate was applied and no log lacked truth (if counted)."""
        missing = bool(self.missing_truth) and not self.allow_missing_truth
        return bool(self.checks) and not (self.failures or self.not_applied or missing)

    def failure_lines(self) -> list[str]:
        """One line per reason the gates failed, naming the row (or log) and the figure."""
        lines = [f"{f.where}: {f.message}" for f in self.failures]
        lines += [
            f"{g.requirement}: checked on no log/camera/method (the metric is n/a on every row)"
            for g in self.not_applied
        ]
        if not self.allow_missing_truth:
            lines += [
                f"{log}: {reason}; the gates cannot be checked (--allow-missing-truth skips it)"
                for log, reason in self.missing_truth
            ]
        return lines

    def format(self) -> str:
        """Say what the gates required and whether they passed, then each failure."""
        on = "" if self.method == "all" else f" on {self.method}"
        asked = ", ".join(c.gate.requirement for c in self.checks)
        checked = sum(c.checked for c in self.checks)
        if self.passed:
            skipped = (
                f"; {len(self.missing_truth)} log(s) without truth skipped"
                if self.missing_truth else ""
            )
            return f"gates{on}: {asked}: passed ({checked} checks{skipped})"
        lines = self.failure_lines()
        head = f"gates{on}: {asked}: FAILED ({len(lines)} of {checked} checks"
        if self.missing_truth and not self.allow_missing_truth:
            head += f", {len(self.missing_truth)} log(s) without truth"
        return "\n".join([head + ")"] + [f"  {line}" for line in lines])

    def to_dict(self) -> dict[str, Any]:
        """Return the verdict as a JSON-ready dict (the ``gates`` key of ``evaluate --json``)."""
        return {
            "passed": self.passed,
            "method": self.method,
            "checks": [c.to_dict() for c in self.checks],
            "failures": [f.to_dict() for f in self.failures],
            "not_applied": [g.to_dict() for g in self.not_applied],
            "missing_truth": [str(log) for log, _ in self.missing_truth],
            "allow_missing_truth": self.allow_missing_truth,
        }


def check_gates(
    suite: SuiteEvaluation,
    gates: Sequence[Gate],
    *,
    allow_missing_truth: bool = False,
    method: str = "all",
) -> GateReport:
    """Check every gate on every row of an evaluation.

    Parameters
    ----------
    suite : SuiteEvaluation
        The evaluated logs (one or several), and those without truth.
    gates : sequence of Gate
    allow_missing_truth : bool
        Skip the logs without truth instead of failing on them.
    method : str
        The method the evaluation was restricted to, for the report.

    Returns
    -------
    GateReport
    """
    failures: list[GateFailure] = []
    checks: list[GateCheck] = []
    rows = suite.rows()
    for gate in gates:
        checked = missing = 0
        for row in rows:
            value = getattr(row.metrics, gate.metric)
            if value is None or (isinstance(value, float) and math.isnan(value)):
                missing += 1
                continue
            checked += 1
            if gate.fails(float(value)):
                failures.append(GateFailure(row.log, row.camera, row.method, gate, float(value)))
        checks.append(GateCheck(gate, checked, missing))
    # Report failures row by row (log order), each row's gates in the order given.
    order = {(r.log, r.camera, r.method): i for i, r in enumerate(rows)}
    failures.sort(key=lambda f: order[(f.log, f.camera, f.method)])
    return GateReport(
        checks=tuple(checks),
        failures=tuple(failures),
        missing_truth=tuple((s.log, s.reason) for s in suite.no_truth),
        allow_missing_truth=allow_missing_truth,
        method=method,
    )

"""JUnit XML of an evaluation, the test report format CI servers display.

One ``<testsuite name="topolog evaluate">`` holds one ``<testcase>`` per log x camera x method
(``classname`` the log's path without its suffix, ``name`` ``CAMERA METHOD``, ``file`` the log),
with a ``<failure>`` per gate it fails (``message`` naming the metric, its value and the bound) and
its metrics in ``<system-out>``. A log without truth is one test case ``truth``: ``<skipped>``, or a
``<failure>`` when gates are given and ``--allow-missing-truth`` is not; an unreadable log is one
test case ``evaluate`` with an ``<error>``; a gate that could be checked nowhere is a failed test
case of its own (``classname`` ``gates``). GitLab (``artifacts:reports:junit``) and Jenkins
(``junit``) read this shape; on GitHub Actions a JUnit reporter action does.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from topolog.evaluation.gates import GateFailure, GateReport
from topolog.evaluation.suite import Row, SuiteEvaluation

SUITE_NAME = "topolog evaluate"


def _classname(log: Path) -> str:
    """Name a log's test cases: its path without suffix or dots (viewers split names at dots)."""
    from topolog.batch.inputs import log_stem

    return str(log.parent / log_stem(log)).replace(".", "_")


def _metrics_text(row: Row) -> str:
    values = row.metrics.to_dict()
    parts = [f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()]
    parts.append(f"random_mean_f1={row.evaluation.baseline.mean_f1:.4g}")
    return " ".join(parts)


def junit_element(suite: SuiteEvaluation, gates: GateReport | None = None) -> ET.Element:
    """Build the JUnit document of an evaluation and its gates' verdict.

    Parameters
    ----------
    suite : SuiteEvaluation
    gates : GateReport, optional
        Without gates every evaluated row is a passing test case.

    Returns
    -------
    xml.etree.ElementTree.Element
        The ``<testsuites>`` root.
    """
    failures: dict[tuple[Path, str, str], list[GateFailure]] = {}
    for failure in gates.failures if gates is not None else ():
        failures.setdefault((failure.log, failure.camera, failure.method), []).append(failure)
    root = ET.Element("testsuites", name=SUITE_NAME)
    node = ET.SubElement(root, "testsuite", name=SUITE_NAME)
    if gates is not None and gates.checks:
        properties = ET.SubElement(node, "properties")
        for check in gates.checks:
            ET.SubElement(properties, "property", name="gate", value=check.gate.requirement)
        ET.SubElement(properties, "property", name="method", value=gates.method)
    counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}

    def case(classname: str, name: str, log: Path | None = None) -> ET.Element:
        counts["tests"] += 1
        element = ET.SubElement(node, "testcase", classname=classname, name=name)
        if log is not None:
            element.set("file", str(log))
        return element

    for row in suite.rows():
        element = case(_classname(row.log), f"{row.camera} {row.method}", row.log)
        mine = failures.get((row.log, row.camera, row.method), [])
        for failure in mine:
            ET.SubElement(element, "failure", message=failure.message, type="gate").text = (
                f"{failure.where}: {failure.message}"
            )
        counts["failures"] += bool(mine)
        ET.SubElement(element, "system-out").text = _metrics_text(row)
    gated = gates is not None and bool(gates.checks)
    for missing in suite.no_truth:
        element = case(_classname(missing.log), "truth", missing.log)
        if gated and gates is not None and not gates.allow_missing_truth:
            ET.SubElement(element, "failure", message=missing.reason, type="missing truth").text = (
                f"{missing.log}: {missing.reason}; the gates cannot be checked "
                "(--allow-missing-truth skips it)"
            )
            counts["failures"] += 1
        else:
            ET.SubElement(element, "skipped", message=missing.reason)
            counts["skipped"] += 1
    for unreadable in suite.errors:
        element = case(_classname(unreadable.log), "evaluate", unreadable.log)
        ET.SubElement(element, "error", message=unreadable.reason, type="TopologError")
        counts["errors"] += 1
    for gate in gates.not_applied if gates is not None else ():
        element = case("gates", gate.requirement)
        message = "checked on no log/camera/method: the metric is n/a on every row"
        ET.SubElement(element, "failure", message=message, type="gate")
        counts["failures"] += 1
    node.set("time", f"{sum(suite.seconds.values()):.3f}")
    for key, value in counts.items():
        root.set(key, str(value))
        node.set(key, str(value))
    ET.indent(root)
    return root


def junit_xml(suite: SuiteEvaluation, gates: GateReport | None = None) -> bytes:
    """Return the JUnit XML of an evaluation (:func:`junit_element`), UTF-8 with a declaration."""
    return ET.tostring(junit_element(suite, gates), encoding="utf-8", xml_declaration=True)


def write_junit(path: str | Path, suite: SuiteEvaluation, gates: GateReport | None = None) -> Path:
    """Write the JUnit XML of an evaluation to ``path``, atomically.

    Parameters
    ----------
    path : str or Path
    suite : SuiteEvaluation
    gates : GateReport, optional

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        The file cannot be written.
    """
    from topolog.output.atomic import write_text_file

    target = Path(path)
    write_text_file(target, junit_xml(suite, gates) + b"\n")
    return target

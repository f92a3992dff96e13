"""Gates and pooling on hand-made metrics: which rows fail, what is said, how rows pool."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from topolog.errors import ParameterError
from topolog.evaluation.baseline import BaselineResult
from topolog.evaluation.gates import GATE_METRICS, Gate, check_gates, parse_gates
from topolog.evaluation.junit import junit_xml
from topolog.evaluation.logs import CameraEvaluation, LogEvaluation, MethodEvaluation
from topolog.evaluation.scores import Metrics
from topolog.evaluation.suite import SuiteEvaluation, Unevaluated, pool

CAMERA = "/cam/image"


def _metrics(tp: int, fp: int, fn: int, n: int = 100, **extra: float | None) -> Metrics:
    det, true = tp + fp, tp + fn
    precision = tp / det if det else 1.0
    recall = tp / true if true else 1.0
    f1 = 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 1.0
    values: dict[str, float | None] = dict(
        transition_detection_rate=recall, covering=0.8, uninformative_pct=None,
        incoherent_pct=None, over_segmentation=1.0, under_segmentation=1.0,
        revisit_accuracy=None, adjusted_rand_index=0.5,
    )
    values.update(extra)
    return Metrics(n_frames=n, n_true_changes=true, n_detections=det, true_positives=tp,
                   false_positives=fp, false_negatives=fn, precision=precision, recall=recall,
                   f1=f1, margin_frames=5, margin_s=None, **values)  # type: ignore[arg-type]


def _log(name: str, **methods: Metrics) -> LogEvaluation:
    baseline = BaselineResult(mean_f1=0.2, p80_f1=0.3, trials=10, n_detections=1)
    evaluations = {m: MethodEvaluation(x, baseline) for m, x in methods.items()}
    return LogEvaluation(Path(name), "truth.csv", "channels",
                         {CAMERA: CameraEvaluation(CAMERA, 100, evaluations)})


@pytest.fixture
def suite() -> SuiteEvaluation:
    return SuiteEvaluation(
        (_log("a.mcap", gist=_metrics(4, 4, 0), bubble=_metrics(4, 0, 0)),
         _log("b.mcap", gist=_metrics(1, 1, 3), bubble=_metrics(3, 0, 1))),
        no_truth=(Unevaluated(Path("c.mcap"), "no truth: no c.truth.csv beside it"),),
    )


def test_parse_names_and_refusals() -> None:
    assert parse_gates(["f1=0.8"], ["false_positives=3"]) == (
        Gate("f1", 0.8, "under"), Gate("false_positives", 3.0, "over"))
    assert set(GATE_METRICS) >= {"f1", "precision", "recall", "revisit_accuracy"}
    assert "margin_frames" not in GATE_METRICS
    with pytest.raises(ParameterError, match="unknown metric 'F1'.*precision, recall, f1"):
        Gate.parse("F1=0.8")
    for bad in ("f1", "f1=", "f1=high", "f1=nan", "=0.8"):
        with pytest.raises(ParameterError, match="--fail-under"):
            Gate.parse(bad)
    with pytest.raises(ParameterError, match="--fail-over"):
        Gate.parse("recall", "over")
    with pytest.raises(ParameterError, match="f1=0.5 and --fail-over f1=0.2 cannot both pass"):
        parse_gates(["f1=0.5"], ["f1=0.2"])
    assert len(parse_gates(["f1=0.5"], ["f1=0.5", "recall=0.1"])) == 3  # a band of one value


def test_the_bound_itself_passes() -> None:
    floor, ceiling = Gate("f1", 0.5), Gate("false_positives", 2, "over")
    assert not floor.fails(0.5) and floor.fails(0.4999) and not floor.fails(1.0)
    assert not ceiling.fails(2) and ceiling.fails(3)


def test_every_failing_row_is_named(suite: SuiteEvaluation) -> None:
    report = check_gates(suite, parse_gates(["f1=0.6", "recall=0.9"]), allow_missing_truth=True)
    assert not report.passed
    failed = [(f.log.name, f.method, f.gate.metric) for f in report.failures]
    # a: gist f1 0.667 passes; b: gist f1 0.333 and recall 0.25 fail, bubble recall 0.75 fails.
    assert failed == [("b.mcap", "gist", "f1"), ("b.mcap", "gist", "recall"),
                      ("b.mcap", "bubble", "recall")]
    lines = report.failure_lines()
    assert lines[0] == f"b.mcap {CAMERA} gist: f1 = 0.3333 < 0.6 (floor)"
    text = report.format()
    assert text.startswith("gates: f1 >= 0.6, recall >= 0.9: FAILED (3 of 8 checks)")
    assert all(line in text for line in lines)


def test_a_value_next_to_the_bound_is_shown_on_its_side() -> None:
    one = SuiteEvaluation((_log("a.mcap", gist=_metrics(2, 0, 0, covering=0.79999)),))
    report = check_gates(one, [Gate("covering", 0.8)])
    assert report.failures[0].message == "covering = 0.79999 < 0.8 (floor)"


def test_missing_truth_fails_a_gate_unless_allowed(suite: SuiteEvaluation) -> None:
    gates = parse_gates(["precision=0.1"])
    strict = check_gates(suite, gates)
    assert not strict.failures and not strict.passed
    assert any("c.mcap: no truth" in line and "--allow-missing-truth" in line
               for line in strict.failure_lines())
    lenient = check_gates(suite, gates, allow_missing_truth=True)
    assert lenient.passed and "1 log(s) without truth skipped" in lenient.format()


def test_a_metric_that_applies_nowhere_fails_and_elsewhere_is_skipped(
    suite: SuiteEvaluation,
) -> None:
    report = check_gates(suite, parse_gates(["revisit_accuracy=0.5"]), allow_missing_truth=True)
    assert not report.passed and report.not_applied == (Gate("revisit_accuracy", 0.5),)
    assert "checked on no log/camera/method" in report.format()
    mixed = SuiteEvaluation((_log("a.mcap", gist=_metrics(1, 0, 0, revisit_accuracy=0.75),
                                  bubble=_metrics(1, 0, 0)),))
    report = check_gates(mixed, parse_gates(["revisit_accuracy=0.5"]))
    assert report.passed
    assert report.checks[0].checked == 1 and report.checks[0].not_applicable == 1


def test_pooling_sums_counts_and_weights_the_rest_by_frames() -> None:
    a, b = _metrics(4, 4, 0, n=300, covering=1.0), _metrics(1, 1, 3, n=100, covering=0.6)
    pooled = pool([a, b])
    assert (pooled.true_positives, pooled.false_positives, pooled.false_negatives) == (5, 5, 3)
    assert pooled.n_frames == 400 and pooled.n_detections == 10 and pooled.n_true_changes == 8
    assert pooled.precision == 0.5 and pooled.recall == 5 / 8
    assert pooled.f1 == pytest.approx(2 * 5 / (2 * 5 + 5 + 3))
    assert pooled.covering == pytest.approx((300 * 1.0 + 100 * 0.6) / 400)
    assert pooled.revisit_accuracy is None and pooled.margin_frames == 5
    only_one = pool([a, dataclasses.replace(b, adjusted_rand_index=None)])
    assert only_one.adjusted_rand_index == a.adjusted_rand_index


def test_pooled_rows_and_shapes(suite: SuiteEvaluation) -> None:
    out = suite.to_dict()
    assert set(out) == {"logs", "aggregate", "no_truth", "errors", "gates"}
    assert out["gates"] == {"passed": True, "checks": []}
    gist = out["aggregate"]["methods"]["gist"]
    assert gist["streams"] == 2 and gist["logs"] == 2 and gist["true_positives"] == 5
    assert out["no_truth"] == [{"log": "c.mcap", "reason": "no truth: no c.truth.csv beside it"}]
    text = suite.format()
    assert text.splitlines()[0] == "3 logs: 2 evaluated (2 from their channels, 0 computed in " \
        "memory), 1 without truth, 0 unreadable"
    assert "pooled over 2 logs" in text and "c.mcap: no truth" in text


def test_junit_cases_failures_and_skips(suite: SuiteEvaluation) -> None:
    broken = dataclasses.replace(suite, errors=(Unevaluated(Path("d.mcap"), "d.mcap: bad"),))
    report = check_gates(broken, parse_gates(["f1=0.6"]))
    root = ET.fromstring(junit_xml(broken, report))
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("6", "2", "1")
    cases = {(c.get("classname"), c.get("name")): c for c in root.iter("testcase")}
    assert set(cases) == {("a", f"{CAMERA} gist"), ("a", f"{CAMERA} bubble"),
                          ("b", f"{CAMERA} gist"), ("b", f"{CAMERA} bubble"),
                          ("c", "truth"), ("d", "evaluate")}
    failure = cases[("b", f"{CAMERA} gist")].find("failure")
    assert failure is not None and failure.get("message") == "f1 = 0.3333 < 0.6 (floor)"
    assert cases[("a", f"{CAMERA} gist")].find("failure") is None
    assert "f1=0.6667" in (cases[("a", f"{CAMERA} gist")].findtext("system-out") or "")
    assert cases[("c", "truth")].find("failure") is not None  # a gate needs every log's truth
    assert cases[("d", "evaluate")].find("error") is not None
    allowed = check_gates(suite, parse_gates(["f1=0.1"]), allow_missing_truth=True)
    root = ET.fromstring(junit_xml(suite, allowed))
    assert (root.get("failures"), root.get("skipped")) == ("0", "1")
    assert [p.get("value") for p in root.iter("property") if p.get("name") == "gate"] == [
        "f1 >= 0.1"]

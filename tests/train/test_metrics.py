"""AP@0.5 (VOC all-point), the confusion matrix, and the eval CLI on hand-built cases."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from strawpick.cli import main
from strawpick.metrics import (
    ClassCurve,
    GroundTruth,
    all_point_ap,
    class_curve,
    confusion_matrix,
    operating_point,
    threshold_for_precision,
    threshold_for_recall,
)
from strawpick.train.detector.evaluate import (
    EvalResult,
    operating_point_lines,
    runtime_thresholds,
    usefulness_warnings,
)
from strawpick.train.metrics import coco_map
from strawpick.types import Detections


def _dets(boxes: list, scores: list, classes: list) -> Detections:
    return Detections(
        np.array(boxes, np.float32).reshape(-1, 4),
        np.array(scores, np.float32),
        np.array(classes, np.int64),
    )


def _truth(boxes: list, classes: list) -> GroundTruth:
    return GroundTruth(np.array(boxes, float).reshape(-1, 4), np.array(classes), 100, 100)


def test_all_point_interpolation() -> None:
    # TP, FP, TP over 2 truths: recall 0.5, 0.5, 1; precision 1, 0.5, 2/3
    ap = all_point_ap(np.array([0.5, 0.5, 1.0]), np.array([1.0, 0.5, 2 / 3]))
    assert ap == pytest.approx(0.5 * 1.0 + 0.5 * 2 / 3)


def test_class_curve_greedy_matching() -> None:
    truths = [_truth([[0, 0, 10, 10], [50, 50, 70, 70]], [0, 0])]
    dets = [
        _dets(
            [[0, 0, 10, 10], [1, 1, 10, 10], [50, 50, 70, 71], [80, 80, 90, 90]],
            [0.9, 0.8, 0.7, 0.95],
            [0, 0, 0, 0],
        )
    ]
    curve = class_curve(dets, truths, 0)
    # order by score: FP (no truth), TP, FP (duplicate of the matched box), TP
    assert curve.recall.tolist() == [0.0, 0.5, 0.5, 1.0]
    assert curve.precision.tolist() == pytest.approx([0.0, 0.5, 1 / 3, 0.5])
    assert curve.ap == pytest.approx(0.5 * 0.5 + 0.5 * 0.5)
    assert curve.n_truth == 2
    perfect = class_curve([_dets([[0, 0, 10, 10]], [0.5], [0])], [_truth([[0, 0, 10, 10]], [0])], 0)
    assert perfect.ap == 1.0
    m5095, m50 = coco_map([_dets([[0, 0, 10, 10]], [0.5], [0])], [_truth([[0, 0, 10, 10]], [0])], 1)
    assert m5095 == pytest.approx(1.0) and m50 == pytest.approx(1.0)


def test_confusion_ripe_unripe() -> None:
    truths = [_truth([[0, 0, 10, 10], [20, 20, 30, 30], [50, 50, 60, 60]], [0, 1, 1])]
    dets = [
        _dets(
            [[0, 0, 10, 10], [20, 20, 30, 30], [80, 80, 90, 90], [50, 50, 60, 60]],
            [0.9, 0.8, 0.75, 0.3],
            [0, 0, 1, 1],
        )
    ]
    m = confusion_matrix(dets, truths, 2, conf=0.7)
    # ripe->ripe 1, unripe->ripe 1, unripe missed (its detection is below 0.7), one false unripe
    assert m.tolist() == [[1, 0, 0], [1, 0, 1], [0, 1, 0]]


def _result(ap50: tuple, scores: list, confusion: list) -> EvalResult:
    curves = tuple(
        ClassCurve(np.zeros(len(s)), np.zeros(len(s)), np.array(s), a, 3)
        for a, s in zip(ap50, scores, strict=True)
    )
    names = ("ripe", "unripe")
    return EvalResult(names, ap50, 0.0, 0.0, 0.0, np.array(confusion), curves)


def test_evaluation_says_when_the_model_is_useless() -> None:
    none = _result((0.0, 0.0), [[], []], [[0, 0, 3], [0, 0, 3], [0, 0, 0]])
    lines = usefulness_warnings(none, 0.7)
    assert lines[0].startswith("the model detects nothing on this split")
    assert "AP@0.5 of 'ripe' is 0: none of its 3 boxes" in lines[1] and len(lines) == 3
    weak = _result((0.4, 0.2), [[0.3, 0.1], [0.2]], [[0, 0, 3], [0, 0, 3], [0, 0, 0]])
    assert usefulness_warnings(weak, 0.7) == [
        "no detection reaches confidence 0.7 (the runtime's threshold): on the robot this "
        "model reports no berries (3 weaker detections)"
    ]
    good = _result((0.9, 0.0), [[0.9], [0.8]], [[3, 0, 0], [0, 0, 3], [0, 1, 0]])
    assert usefulness_warnings(good, 0.7) == [
        "AP@0.5 of 'unripe' is 0: none of its 3 boxes is found"
    ]
    fine = _result((0.9, 0.5), [[0.9], [0.8]], [[3, 0, 0], [0, 2, 1], [0, 1, 0]])
    assert usefulness_warnings(fine, 0.7) == []


def _hand_curve() -> ClassCurve:
    """Six detections of one class, in descending score, against five labelled boxes: hits
    1 1 0 1 1 0 -> recall .2 .4 .4 .6 .8 .8, precision 1 1 2/3 3/4 4/5 2/3."""
    tp = np.array([1, 1, 0, 1, 1, 0])
    ctp = np.cumsum(tp)
    recall, precision = ctp / 5, ctp / np.arange(1, 7)
    scores = np.array([0.9, 0.8, 0.6, 0.45, 0.3, 0.1])
    return ClassCurve(recall, precision, scores, all_point_ap(recall, precision), 5)


def test_operating_points_on_a_hand_made_curve() -> None:
    curve = _hand_curve()
    p = operating_point(curve, 0.5)
    assert (p.detections, p.true_positives, p.recall) == (3, 2, 0.4)
    assert p.precision == pytest.approx(2 / 3)
    # over the threshold, strictly, as the runtime keeps a detection
    assert operating_point(curve, 0.45).detections == 3
    assert operating_point(curve, 0.44).detections == 4
    empty = operating_point(curve, 0.95)
    assert empty.detections == 0 and empty.recall == 0.0 and np.isnan(empty.precision)
    # the highest threshold on the 0.01 grid reaching the recall: just under the detection's
    # score that reaches it
    at80 = threshold_for_recall(curve, 0.8)
    assert at80 is not None and at80.threshold == pytest.approx(0.29)
    assert (at80.recall, at80.precision, at80.detections) == (0.8, 0.8, 5)
    at60 = threshold_for_recall(curve, 0.6)
    assert at60 is not None and at60.threshold == pytest.approx(0.44)
    assert (at60.recall, at60.precision) == (0.6, 0.75)
    assert threshold_for_recall(curve, 0.45).threshold == pytest.approx(0.44)
    coarse = threshold_for_recall(curve, 0.6, step=0.1)
    assert coarse is not None and coarse.threshold == pytest.approx(0.4)
    assert threshold_for_recall(curve, 0.9) is None  # the curve ends at 0.8
    # the highest recall at a precision floor: the lowest threshold keeping it
    floor80 = threshold_for_precision(curve, 0.8)
    assert floor80 is not None and floor80.threshold == pytest.approx(0.1)
    assert (floor80.recall, floor80.precision) == (0.8, 0.8)
    floor90 = threshold_for_precision(curve, 0.9)
    assert floor90 is not None and floor90.threshold == pytest.approx(0.6)
    assert (floor90.recall, floor90.precision, floor90.detections) == (0.4, 1.0, 2)
    none = ClassCurve(np.zeros(0), np.zeros(0), np.zeros(0), float("nan"), 0)
    assert threshold_for_recall(none, 0.8) is None and threshold_for_precision(none, 0.9) is None
    with pytest.raises(ValueError, match="target"):
        threshold_for_recall(curve, 1.5)


def test_the_evaluation_reports_the_runtime_operating_points(tmp_path: Path) -> None:
    assert runtime_thresholds(("ripe", "unripe"), 0.7, 0.4) == (0.7, 0.4)
    assert runtime_thresholds(("unripe", "ripe"), 0.7, 0.4) == (0.4, 0.7)
    assert runtime_thresholds(("berry",), 0.7, 0.4) == (0.7,)  # no roles: one threshold
    curve = _hand_curve()
    result = EvalResult(
        ("ripe", "unripe"), (curve.ap, curve.ap), 0.0, 0.0, 0.0, np.zeros((3, 3), np.int64),
        (curve, curve), (0.7, 0.4), 0.8, 0.9,
    )  # fmt: skip
    ripe, unripe = result.operating_points()
    assert ripe["runtime"].threshold == 0.7 and ripe["runtime"].detections == 2
    assert unripe["runtime"].threshold == 0.4 and unripe["runtime"].recall == 0.6
    assert unripe["recall_target"].threshold == pytest.approx(0.29)
    assert unripe["precision_floor"].threshold == pytest.approx(0.6)
    lines = operating_point_lines(result)
    assert any(
        line.startswith("unripe") and "runtime" in line and "0.40" in line and "60.0%" in line
        for line in lines
    )
    assert any("recall >= 80%" in line and "0.29" in line for line in lines)
    from types import SimpleNamespace

    from strawpick.train.detector.evaluate import write_eval_outputs

    no_images = SimpleNamespace(ds=SimpleNamespace(samples=[]))  # the detections' image names
    paths = write_eval_outputs(result, [], no_images, tmp_path)  # type: ignore[arg-type]
    points = json.loads(paths["metrics"].read_text())["operating_points"]
    assert points["unripe"]["runtime"]["recall"] == 0.6
    assert points["unripe"]["recall_target"]["threshold"] == pytest.approx(0.29)
    assert paths["pr_curves"].stat().st_size > 0
    short = EvalResult(
        ("ripe",), (curve.ap,), 0.0, 0.0, 0.0, np.zeros((2, 2), np.int64), (curve,), (), 0.95
    )
    (points,) = short.operating_points()  # no runtime thresholds given: no runtime point
    assert set(points) == {"recall_target", "precision_floor"} and points["recall_target"] is None
    assert any("not reached" in line for line in operating_point_lines(short))


def test_train_and_eval_commands(
    tmp_path: Path, synthetic: Path, make_cfg: Callable, capsys: pytest.CaptureFixture
) -> None:
    cfg = make_cfg(tmp_path, batch=2, subdivisions=1, burn_in=0, policy="constant")
    out = tmp_path / "run"
    conf = tmp_path / "train.yaml"
    conf.write_text("progress: false\ntensorboard: false\naugment: false\n")
    argv = [
        "train",
        "detector",
        "--cfg",
        str(cfg),
        "--data",
        str(synthetic),
        "--max-batches",
        "2",
        "--out",
        str(out),
        "--workers",
        "0",
        "--config",
        str(conf),
    ]
    assert main(argv) == 0
    assert "trained 2 steps" in capsys.readouterr().out
    assert main(argv) == 2  # the run folder holds last.pt: refused without --resume
    assert "--resume" in capsys.readouterr().err
    ev = tmp_path / "eval"
    assert (
        main(
            [
                "eval",
                "detector",
                "--cfg",
                str(cfg),
                "--weights",
                str(out / "last.weights"),
                "--data",
                str(synthetic),
                "--out",
                str(ev),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    printed = captured.out
    assert "AP@0.5 ripe" in printed and "mAP@0.5:0.95" in printed
    assert "true ripe" in printed and "true none" in printed  # the confusion has its labels
    assert f"wrote into {ev}/ (--out): metrics.json" in printed
    # two steps from random weights: nothing reaches the runtime's 0.7, and it says so
    assert "warning:" in captured.err and "confidence 0.7" in captured.err
    metrics = json.loads((ev / "metrics.json").read_text())
    assert set(metrics) >= {"map50", "map50_95", "ap50/ripe", "ap50/unripe", "confusion"}
    assert set(metrics["operating_points"]["unripe"]) == {
        "runtime",
        "recall_target",
        "precision_floor",
    }
    assert "operating points on the PR curves" in printed
    assert (ev / "pr_curves.png").stat().st_size > 0
    assert (
        main(
            [
                "eval",
                "detector",
                "--cfg",
                str(cfg),
                "--weights",
                str(tmp_path / "no.pt"),
                "--data",
                str(synthetic),
                "--out",
                str(ev),
            ]
        )
        == 2
    )

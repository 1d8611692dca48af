"""Per-class confidence thresholds: the target class at DetectorConfig.conf_threshold, the
obstacle classes at obstacle_threshold, resolved from the model's class names, validated, and
carried by the bundle."""

import math

import numpy as np
import pytest
import torch

from strawpick.config import ConfigError, from_mapping, save_yaml
from strawpick.constants import DETECTION_CONFIDENCE, OBSTACLE_CONFIDENCE
from strawpick.errors import UsageError
from strawpick.export.bundle import make_bundle
from strawpick.geometry import make_transform
from strawpick.models.cli import class_conf
from strawpick.models.inference import DetectOptions, select
from strawpick.runtime.bundle import load_bundle, perception_loop
from strawpick.runtime.calibration import save_extrinsic
from strawpick.runtime.class_roles import ClassRolesError, class_roles
from strawpick.runtime.decode import select_detections
from strawpick.runtime.detector import DetectorConfig, class_thresholds, describe_thresholds
from strawpick.runtime.perception import PerceptionConfig
from strawpick.runtime.picking_config import PickingConfig

# three boxes far apart (no NMS between them); classes (ripe, unripe)
BOXES = np.array([[0, 0, 10, 10], [50, 50, 60, 60], [100, 100, 110, 110]], np.float32)
SCORES = np.array([[0.02, 0.5], [0.5, 0.01], [0.8, 0.1]], np.float32)


def test_an_unripe_score_of_0_5_is_kept_at_0_4_and_a_ripe_one_dropped_at_0_7():
    boxes, scores, classes = select_detections(BOXES, SCORES, np.array([0.7, 0.4]), 0.45)
    order = np.argsort(boxes[:, 0])
    np.testing.assert_array_equal(boxes[order], BOXES[[0, 2]])
    np.testing.assert_array_equal(classes[order], [1, 0])
    np.testing.assert_allclose(scores[order], [0.5, 0.8])
    # one threshold for every class: 0.7 drops the unripe 0.5 too, 0.4 keeps the ripe 0.5
    assert select_detections(BOXES, SCORES, 0.7, 0.45)[2].tolist() == [0]
    assert sorted(select_detections(BOXES, SCORES, 0.4, 0.45)[2].tolist()) == [0, 0, 1]
    # the same thresholds in torch (strawpick detect)
    b, s, c = select(
        torch.from_numpy(BOXES), torch.ones(3), torch.from_numpy(SCORES), (0.7, 0.4), 0.45,
        "default", 0.6,
    )  # fmt: skip
    assert sorted(c.tolist()) == [0, 1] and sorted(s.tolist()) == pytest.approx([0.5, 0.8])
    with pytest.raises(ValueError, match="3 thresholds for 2 classes"):
        select_detections(BOXES, SCORES, np.array([0.7, 0.4, 0.3]), 0.45)


def test_a_threshold_equal_to_the_score_drops_it_as_darknet_does():
    # the score must be over its class's threshold, not equal to it
    kept = select_detections(BOXES, SCORES, np.array([0.8, 0.5]), 0.45)[1]
    assert kept.size == 0


def test_the_thresholds_follow_the_names_not_the_index():
    config = DetectorConfig(conf_threshold=0.7, obstacle_threshold=0.4)
    np.testing.assert_allclose(class_thresholds(config, ("ripe", "unripe")), [0.7, 0.4])
    np.testing.assert_allclose(class_thresholds(config, ("unripe", "ripe")), [0.4, 0.7])
    # roles from a picking config's names
    roles = class_roles(("red", "green", "white"), "red", ("green", "white"))
    np.testing.assert_allclose(
        class_thresholds(config, ("red", "green", "white"), roles), [0.7, 0.4, 0.4]
    )
    # names the default roles cannot map: every class at conf_threshold
    np.testing.assert_allclose(class_thresholds(config, ("berry", "leaf")), [0.7, 0.7])
    with pytest.raises(ClassRolesError, match="given with classes"):
        class_thresholds(config, ("ripe", "unripe"), roles)
    assert describe_thresholds(("ripe", "unripe"), [0.7, 0.4]) == (
        "thresholds: 'ripe' 0.7, 'unripe' 0.4"
    )


def test_the_defaults_are_the_constants():
    config = DetectorConfig()
    assert config.conf_threshold == DETECTION_CONFIDENCE == 0.7
    assert config.obstacle_threshold == OBSTACLE_CONFIDENCE
    assert 0.0 < OBSTACLE_CONFIDENCE <= DETECTION_CONFIDENCE


@pytest.mark.parametrize("value", [math.nan, math.inf, -0.1, 1.5])
def test_an_obstacle_threshold_outside_0_1_or_not_finite_is_refused(value):
    with pytest.raises(ConfigError, match="DetectorConfig.obstacle_threshold"):
        DetectorConfig(obstacle_threshold=value)
    with pytest.raises(ConfigError, match="perception.yaml.*obstacle_threshold"):
        from_mapping(
            PerceptionConfig, {"detector": {"obstacle_threshold": value}}, "perception.yaml"
        )


def test_the_perception_yaml_sets_it():
    config = from_mapping(PerceptionConfig, {"detector": {"obstacle_threshold": 0.25}})
    assert config.detector.obstacle_threshold == 0.25
    assert config.detector.conf_threshold == DETECTION_CONFIDENCE
    with pytest.raises(ConfigError, match="expected a number"):
        from_mapping(PerceptionConfig, {"detector": {"obstacle_threshold": "low"}})


def test_strawpick_detect_thresholds():
    assert class_conf(("ripe", "unripe"), 0.7, 0.3) == {"ripe": 0.7, "unripe": 0.3}
    assert class_conf(("Unripe ", "ripe"), 0.6, 0.3) == {"Unripe ": 0.3, "ripe": 0.6}
    assert class_conf(("berry", "leaf"), 0.6, 0.3) == {"berry": 0.6, "leaf": 0.6}
    with pytest.raises(ValueError, match="class_conf"):
        DetectOptions(class_conf=(0.7, math.nan))
    for conf, obstacle, flag in ((math.nan, 0.3, "--conf"), (0.7, 1.2, "--obstacle-conf")):
        with pytest.raises(UsageError, match=f"{flag} .*: a score threshold is in"):
            class_conf(("ripe", "unripe"), conf, obstacle)


def test_the_bundle_carries_the_thresholds_and_prints_them(tmp_path, capsys, tiny_detector):
    from strawpick.cli import main

    det = tiny_detector(tmp_path / "det.onnx", ("unripe", "ripe"))
    calib = save_extrinsic(make_transform(np.eye(3), [0.0, 0.0, 0.5]), tmp_path / "calib.yaml")
    config = PerceptionConfig(detector=DetectorConfig(conf_threshold=0.65, obstacle_threshold=0.3))
    perception = save_yaml(config, tmp_path / "p.yaml")
    bundle = make_bundle(tmp_path / "bundle", det, calib, perception_config=perception)
    loaded = load_bundle(bundle.folder)
    assert loaded.perception.detector == config.detector
    loop = perception_loop(loaded, camera=None)
    np.testing.assert_allclose(loop.detector.thresholds, [0.3, 0.65])  # unripe, ripe
    rc = main(
        ["export", "bundle", "--detector", str(det), "--calibration", str(calib),
         "--perception-config", str(perception), "--out", str(tmp_path / "b")]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0 and "thresholds: 'unripe' 0.3, 'ripe' 0.65" in out
    # a picking config that names other classes: its obstacles get the obstacle threshold
    det2 = tiny_detector(tmp_path / "det2.onnx", ("red", "green"))
    picking = save_yaml(
        PickingConfig(target_class="red", obstacle_classes=("green",)), tmp_path / "pick.yaml"
    )
    other = make_bundle(tmp_path / "b2", det2, calib, None, perception, picking)
    loop = perception_loop(load_bundle(other.folder), camera=None)
    np.testing.assert_allclose(loop.detector.thresholds, [0.65, 0.3])

"""Class roles from the model's class names: the target and the obstacles, never an index.

A detector exported with the names ``unripe, ripe`` picks class 1; names that cannot be mapped
are refused by the perception loop and by the bundle, and the bundle says what it picks.
"""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

from strawpick.config import ConfigError, save_yaml
from strawpick.export.bundle import make_bundle
from strawpick.runtime.bundle import BundleError, load_bundle
from strawpick.runtime.calibration import save_extrinsic
from strawpick.runtime.class_roles import ClassRolesError, class_roles
from strawpick.runtime.perception import PerceptionConfig, PerceptionLoop
from strawpick.runtime.picking_config import PickingConfig
from strawpick.runtime.tracking.tracker import TrackerConfig
from strawpick.types import Detections

_spec = importlib.util.spec_from_file_location(
    "synthetic_scenes", pathlib.Path(__file__).with_name("synthetic_scenes.py")
)
scenes = sys.modules.setdefault("synthetic_scenes", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(scenes)


def test_the_target_is_the_class_named_ripe_wherever_it_is():
    assert class_roles(("ripe", "unripe")).target == 0
    roles = class_roles(("unripe", "ripe"))
    assert roles.target == 1 and roles.obstacles == (0,) and roles.target_name == "ripe"
    assert roles.describe() == "picks class 1 'ripe'; obstacles: class 0 'unripe'"
    assert class_roles((" Unripe", "RIPE ")).target == 1  # case and blanks do not matter
    roles = class_roles(("leaf", "red", "green"), target="red", obstacles=("green", "leaf"))
    assert roles.target == 1 and roles.obstacles == (0, 2)
    assert class_roles(("ripe",)).obstacles == ()


@pytest.mark.parametrize(
    "names, match",
    [
        (("berry",), "no class is named 'ripe'"),
        (("a", "b"), "no class is named 'ripe'"),
        (("ripe", "unripe", "flower"), "class 2 'flower' is neither the target"),
        (("ripe", "Ripe"), "more than once"),
        ((), "no class names"),
    ],
)
def test_names_that_cannot_be_mapped_are_refused(names, match):
    with pytest.raises(ClassRolesError, match=match):
        class_roles(names, source="det.onnx")


def test_a_target_that_is_also_an_obstacle_is_refused():
    with pytest.raises(ClassRolesError, match="both the target and an obstacle"):
        class_roles(("ripe", "unripe"), target="ripe", obstacles=("ripe", "unripe"))


# --- the perception loop ----------------------------------------------------------------------

CAM_TO_ARM = np.array([[1.0, 0, 0, 0], [0, 0, 1, -0.3], [0, -1, 0, 0.4], [0, 0, 0, 1]])


class SwappedBlobDetector(scenes.BlobDetector):
    """The blob detector of a model exported with the names ``unripe, ripe``: red is 1."""

    def detect(self, color_rgb):
        d = super().detect(color_rgb)
        return Detections(d.boxes_xyxy, d.scores, 1 - d.classes)


def _frames():
    red, green = scenes.RED, scenes.GREEN
    return [
        [
            scenes.Sphere((-0.08, 0.0, 0.45), 0.015, red),
            scenes.Sphere((0.06, -0.04, 0.42), 0.012, green),
            scenes.Sphere((0.0, 0.02, 0.40), 0.016, red),
        ]
        for _ in range(3)
    ]


def test_a_model_named_unripe_ripe_picks_and_tracks_its_class_1():
    config = PerceptionConfig(tracker=TrackerConfig(n_init=2))
    loop = PerceptionLoop(
        scenes.SceneCamera(_frames()),
        SwappedBlobDetector(),
        CAM_TO_ARM,
        config,
        class_names=("unripe", "ripe"),
    )
    assert loop.roles.target == 1 and loop.tracker.config.classes == (1,)
    for _ in range(3):
        snap = loop.snapshot()
    step = loop.last
    ripe_rows = [i for i, c in enumerate(step.detections.classes.tolist()) if c == 1]
    assert len(snap.ripe()) == 2 == len(ripe_rows)  # the two red berries
    assert all(b.track_id is not None for b in snap.ripe())  # tracked: pickable
    assert [b.cls for b in snap.berries].count("unripe") == 1
    assert all(b.track_id is None for b in snap.berries if b.cls == "unripe")


def test_the_loop_refuses_names_it_cannot_map_and_a_contradicting_index():
    cam, det = scenes.SceneCamera(_frames()), SwappedBlobDetector()
    with pytest.raises(ClassRolesError, match="no class is named 'ripe'"):
        PerceptionLoop(cam, det, CAM_TO_ARM, class_names=("a", "b"))
    with pytest.raises(ClassRolesError, match="ripe_class = 0"):
        PerceptionLoop(
            cam, det, CAM_TO_ARM, PerceptionConfig(ripe_class=0), class_names=("unripe", "ripe")
        )
    with pytest.raises(ClassRolesError, match="tracks the target class only"):
        PerceptionLoop(
            cam,
            det,
            CAM_TO_ARM,
            PerceptionConfig(tracker=TrackerConfig(classes=(0, 1))),
            class_names=("unripe", "ripe"),
        )


# --- the bundle -------------------------------------------------------------------------------


def test_a_bundle_says_which_class_it_picks(tmp_path, tiny_detector):
    det = tiny_detector(tmp_path / "det.onnx", ("unripe", "ripe"))
    calib = save_extrinsic(CAM_TO_ARM, tmp_path / "calib.yaml")
    bundle = make_bundle(tmp_path / "bundle", det, calib)
    assert bundle.roles.target == 1 and bundle.roles.names == ("unripe", "ripe")
    assert load_bundle(bundle.folder).roles.describe().startswith("picks class 1 'ripe'")


def test_export_bundle_prints_the_class_it_picks(tmp_path, capsys, tiny_detector):
    from strawpick.cli import main

    det = tiny_detector(tmp_path / "det.onnx", ("unripe", "ripe"))
    calib = save_extrinsic(CAM_TO_ARM, tmp_path / "calib.yaml")
    rc = main(
        ["export", "bundle", "--detector", str(det), "--calibration", str(calib),
         "--out", str(tmp_path / "b")]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0 and "picks class 1 'ripe'; obstacles: class 0 'unripe'" in out


@pytest.mark.parametrize(
    "names, picking, match",
    [
        (("a", "b"), {}, "no class is named 'ripe'"),
        (("ripe", "unripe", "flower"), {}, "'flower' is neither"),
        (("red", "green"), {}, "no class is named 'ripe'"),
    ],
)
def test_a_bundle_whose_names_cannot_be_mapped_is_refused(
    tmp_path, names, picking, match, tiny_detector
):
    det = tiny_detector(tmp_path / "det.onnx", names)
    calib = save_extrinsic(CAM_TO_ARM, tmp_path / "calib.yaml")
    with pytest.raises(BundleError, match=match) as info:
        make_bundle(tmp_path / "bundle", det, calib)
    assert "det.onnx" in str(info.value)  # names the model file
    assert not (tmp_path / "bundle").exists()  # refused before anything was written


def test_the_picking_config_names_the_classes(tmp_path, tiny_detector):
    det = tiny_detector(tmp_path / "det.onnx", ("red", "green"))
    calib = save_extrinsic(CAM_TO_ARM, tmp_path / "calib.yaml")
    picking = save_yaml(
        PickingConfig(target_class="red", obstacle_classes=("green",)), tmp_path / "pick.yaml"
    )
    bundle = make_bundle(tmp_path / "bundle", det, calib, picking_config=picking)
    assert bundle.roles.target == 0 and bundle.roles.target_name == "red"


def test_a_bundle_whose_perception_index_contradicts_the_names_is_refused(tmp_path, tiny_detector):
    det = tiny_detector(tmp_path / "det.onnx", ("unripe", "ripe"))
    calib = save_extrinsic(CAM_TO_ARM, tmp_path / "calib.yaml")
    bundle = make_bundle(tmp_path / "bundle", det, calib)
    save_yaml(PerceptionConfig(ripe_class=0), bundle.folder / "perception.yaml")
    from strawpick.runtime.bundle import write_manifest

    write_manifest(bundle.folder)
    with pytest.raises(BundleError, match="ripe_class 0"):
        load_bundle(bundle.folder)


def test_a_bundle_with_a_nan_picking_config_is_not_verified(tmp_path, tiny_detector):
    """Case 1 of the fail-safe issue: ``gain: .nan`` made a bundle that called itself verified."""
    det = tiny_detector(tmp_path / "det.onnx", ("ripe", "unripe"))
    calib = save_extrinsic(CAM_TO_ARM, tmp_path / "calib.yaml")
    picking = tmp_path / "picking.yaml"
    picking.write_text("control:\n  gain: .nan\n")
    with pytest.raises(ConfigError, match=r"picking.yaml.*ControlConfig.gain = nan is not"):
        make_bundle(tmp_path / "bundle", det, calib, picking_config=picking)
    assert not (tmp_path / "bundle").exists()

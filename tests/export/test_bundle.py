"""Deployment bundles: made, loaded, and refused when checksums or versions do not match."""

import json

import numpy as np
import pytest

from strawpick.config import save_yaml
from strawpick.export.bundle import make_bundle
from strawpick.geometry import make_transform, rotation_z
from strawpick.runtime.bundle import BundleError, load_bundle, write_manifest
from strawpick.runtime.calibration import save_extrinsic
from strawpick.runtime.localisation import LocalisationConfig
from strawpick.runtime.onnx_meta import HeadMeta, ModelMeta
from strawpick.runtime.perception import PerceptionConfig

DET = ModelMeta(
    kind="detector",
    input_width=8,
    input_height=8,
    output="raw",
    class_names=("ripe", "unripe"),
    heads=(HeadMeta(((10.0, 14.0),), 8),),
    model_version="1.2",
    train_config_hash="deadbeef",
)
DESC = ModelMeta(
    kind="descriptor",
    input_width=8,
    input_height=8,
    output="features",
    feature_dim=3,
    model_version="4",
)
EXTRINSIC = make_transform(
    rotation_z(0.2) @ np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]), [0.1, -0.3, 0.5]
)


@pytest.fixture()
def bundle(tmp_path, tiny_onnx):
    det = tiny_onnx(tmp_path / "det.onnx", DET)
    desc = tiny_onnx(tmp_path / "desc.onnx", DESC)
    calib = save_extrinsic(EXTRINSIC, tmp_path / "calib.yaml")
    perception = save_yaml(
        PerceptionConfig(localisation=LocalisationConfig(min_pixels=30)), tmp_path / "p.yaml"
    )
    return make_bundle(tmp_path / "bundle", det, calib, desc, perception)


def test_bundle_round_trip(bundle):
    loaded = load_bundle(bundle.folder)
    assert loaded.perception.localisation.min_pixels == 30
    np.testing.assert_allclose(loaded.camera_to_arm, EXTRINSIC)
    assert loaded.picking.method == "hybrid"
    assert loaded.manifest["models"]["detector.onnx"]["model_version"] == "1.2"
    assert loaded.descriptor_path is not None
    files = loaded.manifest["files"]
    assert set(files) == {
        "detector.onnx",
        "descriptor.onnx",
        "perception.yaml",
        "picking.yaml",
        "calibration.yaml",
    }
    assert all(len(entry["sha256"]) == 64 for entry in files.values())


@pytest.mark.parametrize("name", ["detector.onnx", "perception.yaml", "calibration.yaml"])
def test_changed_file_is_refused(bundle, name):
    path = bundle.folder / name
    path.write_bytes(path.read_bytes() + b"\n")
    with pytest.raises(BundleError, match=f"{name}: checksum"):
        load_bundle(bundle.folder)


def test_missing_file_is_refused(bundle):
    (bundle.folder / "descriptor.onnx").unlink()
    with pytest.raises(BundleError, match="descriptor.onnx: listed in the manifest but missing"):
        load_bundle(bundle.folder)


def test_other_strawpick_version_is_refused(bundle):
    path = bundle.folder / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["strawpick_version"] = "9.1.0"
    path.write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match="made by strawpick 9.1.0"):
        load_bundle(bundle.folder)


def test_model_swapped_with_rewritten_checksums_is_refused(bundle, tmp_path, tiny_onnx):
    # Someone replaces the detector by another version and re-checksums the folder, but the
    # manifest's recorded model version stays: the model's own metadata gives it away.
    recorded = json.loads((bundle.folder / "manifest.json").read_text())["models"]
    other = ModelMeta(**{**DET.__dict__, "model_version": "2.0"})
    tiny_onnx(bundle.folder / "detector.onnx", other)
    write_manifest(bundle.folder)
    manifest = json.loads((bundle.folder / "manifest.json").read_text())
    manifest["models"] = recorded
    (bundle.folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match="model_version is '2.0', the manifest says '1.2'"):
        load_bundle(bundle.folder)


def test_not_a_bundle_and_refusing_to_overwrite(bundle, tmp_path):
    with pytest.raises(BundleError, match="no manifest"):
        load_bundle(tmp_path)
    with pytest.raises(BundleError, match="not empty"):
        make_bundle(bundle.folder, bundle.detector_path, bundle.folder / "calibration.yaml")
    with pytest.raises(BundleError, match="not a detector"):
        make_bundle(tmp_path / "b2", bundle.descriptor_path, bundle.folder / "calibration.yaml")


def test_two_camera_bundle_round_trip(tmp_path, tiny_onnx):
    from strawpick.runtime.bundle import perception_loop

    det = tiny_onnx(tmp_path / "det.onnx", DET)
    first = save_extrinsic(EXTRINSIC, tmp_path / "calib.yaml")
    second_t = make_transform(np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]), [0.2, 0.05, 0.25])
    second = save_extrinsic(second_t, tmp_path / "calib2.yaml")
    made = make_bundle(tmp_path / "b2", det, first, second_calibration=second)
    loaded = load_bundle(made.folder)
    np.testing.assert_allclose(loaded.camera_to_arm, EXTRINSIC)
    assert len(loaded.extra_cameras_to_arm) == 1
    np.testing.assert_allclose(loaded.extra_cameras_to_arm[0], second_t)
    # the manifest's format is that of a one-camera bundle: same files, same version
    assert loaded.manifest["format_version"] == 1
    assert set(loaded.manifest["files"]) == {
        "detector.onnx",
        "perception.yaml",
        "picking.yaml",
        "calibration.yaml",
    }
    # a one-camera bundle has none; a loop with more cameras than calibrated is refused
    one = load_bundle(make_bundle(tmp_path / "b1", det, first).folder)
    assert one.extra_cameras_to_arm == ()
    with pytest.raises(BundleError, match="calibrates 1 camera"):
        perception_loop(one, object(), [object()])

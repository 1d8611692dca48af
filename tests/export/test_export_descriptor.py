"""Descriptor export: parity with torch, metadata round trip, one batched call per frame."""

import numpy as np
import pytest
import torch

from strawpick.export.onnx_export import DescriptorExportConfig
from strawpick.export.pipeline import export_and_verify_descriptor, synthetic_images
from strawpick.models.descriptor import Descriptor, DescriptorConfig
from strawpick.runtime.descriptor import OnnxDescriptor
from strawpick.runtime.onnx_meta import MetadataError, read_meta
from strawpick.runtime.tracking.crops import crop_boxes, crops_to_input


def small_descriptor() -> Descriptor:
    torch.manual_seed(0)
    model = Descriptor(DescriptorConfig(input_hw=(32, 16), feature_dim=16))
    with torch.no_grad():  # non-trivial BN statistics, as after training
        for m in model.modules():
            if hasattr(m, "running_var") and m.running_var is not None:
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(0.5, 2.0)
    return model.eval()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    path = tmp_path_factory.mktemp("desc") / "descriptor.onnx"
    lines = []
    result = export_and_verify_descriptor(
        small_descriptor(),
        path,
        DescriptorExportConfig(model_version="3"),
        input_width=16,
        input_height=32,
        feature_dim=16,
        log=lines.append,
    )
    return result, lines


def test_descriptor_export_verifies(exported):
    result, lines = exported
    assert result.report.ok and result.report.max_abs_diff < 1e-4
    assert any("max abs diff" in line for line in lines)


def test_descriptor_metadata_round_trip(exported):
    result, _ = exported
    meta = read_meta(result.path)
    assert meta == result.meta
    assert (meta.kind, meta.input_width, meta.input_height, meta.feature_dim) == (
        "descriptor",
        16,
        32,
        16,
    )
    assert meta.dynamic_batch and meta.model_version == "3"


def test_runtime_descriptor_batches_all_crops_and_matches_torch(exported):
    result, _ = exported
    descriptor = OnnxDescriptor(result.path)
    image = synthetic_images(1, seed=4)[0]
    boxes = np.array([[10, 10, 60, 70], [100, 50, 140, 90], [300, 200, 380, 300]], float)
    features = descriptor.features(image, boxes)
    assert features.shape == (3, 16) and descriptor.calls == 1
    with torch.no_grad():
        ref = small_descriptor()(
            torch.from_numpy(crops_to_input(crop_boxes(image, boxes, (32, 16))))
        )
    np.testing.assert_allclose(features, ref.numpy(), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-5)
    assert descriptor.features(image, np.zeros((0, 4))).shape == (0, 16)


def test_a_detector_file_is_not_a_descriptor(tmp_path, exported):
    import onnx

    from strawpick.runtime.onnx_meta import HeadMeta, ModelMeta

    model = onnx.load(str(exported[0].path))
    fake = ModelMeta(
        kind="detector",
        input_width=16,
        input_height=32,
        output="raw",
        class_names=("ripe", "unripe"),
        heads=(HeadMeta(((1.0, 1.0),), 8),),
    )
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, fake.to_props())
    onnx.save(model, str(tmp_path / "d.onnx"))
    with pytest.raises(MetadataError, match="not a descriptor"):
        OnnxDescriptor(tmp_path / "d.onnx")


@pytest.mark.parametrize("precision", ["fp16", "int8"])
def test_quantised_descriptor_reports_feature_agreement(exported, tmp_path, precision):
    import cv2

    from strawpick.export.quantise import quantise_descriptor

    for i, im in enumerate(synthetic_images(3, seed=8)):
        cv2.imwrite(str(tmp_path / f"{i}.png"), im[:, :, ::-1])
    lines = []
    out = tmp_path / f"d.{precision}.onnx"
    meta = quantise_descriptor(exported[0].path, out, precision, tmp_path, lines.append)
    assert meta.precision == precision and read_meta(out).feature_dim == 16
    assert OnnxDescriptor(out).features(
        synthetic_images(1)[0], np.array([[0, 0, 50, 60.0]])
    ).shape == (1, 16)
    assert any("cosine similarity" in line for line in lines)

"""Fixtures shared across the test folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

#: one colour per berry index, in every rendered sequence
ELLIPSE_COLOURS = np.array(
    [[220, 30, 30], [30, 200, 40], [40, 60, 220], [230, 200, 30], [200, 40, 200]]
)


def render_ellipse_sequence(
    root: Path,
    name: str,
    seed: int,
    n_frames: int,
    colours: np.ndarray = ELLIPSE_COLOURS,
    frame_rate: float = 22,
) -> tuple[Path, list]:
    """A 5-berry swing sequence written as a MOT sequence with frames: berry i a filled
    ellipse of ``colours[i]`` (the most hidden drawn first, behind) -> (folder, swing frames)."""
    import cv2

    from strawpick.datasets.mot import MotWriter
    from strawpick.sim_eval.swing import SwingConfig, generate_swing_sequence

    cfg = SwingConfig(n_berries=5, n_frames=n_frames, unripe_fraction=0.0, occlusion_rate=0.0)
    frames = generate_swing_sequence(cfg, np.random.default_rng(seed))
    with MotWriter(root, name, frame_rate, cfg.width, cfg.height) as w:
        for f in frames:
            image = np.full((cfg.height, cfg.width, 3), 90, np.uint8)
            for i in np.argsort(f.gt_visibility):
                x1, y1, x2, y2 = f.gt_boxes_xyxy[i]
                centre = (int((x1 + x2) / 2), int((y1 + y2) / 2))
                axes = (int((x2 - x1) / 2), int((y2 - y1) / 2))
                cv2.ellipse(image, centre, axes, 0, 0, 360, colours[i].tolist(), -1)
            w.add_frame(
                image,
                gt_ids=f.gt_ids,
                gt_boxes_xyxy=f.gt_boxes_xyxy,
                gt_classes=f.gt_classes,
                gt_visibility=f.gt_visibility,
                detections=f.detections,
            )
    return root / name, frames


@pytest.fixture(scope="session")
def ellipse_sequence():
    """:func:`render_ellipse_sequence`, for tests in any folder."""
    return render_ellipse_sequence


def make_roboflow_export(
    root: Path, n_train: int = 4, n_valid: int = 2, yaml_text: str | None = None
) -> Path:
    """A small Roboflow-style "YOLOv8" export under ``root``: ``data.yaml`` (``train:
    ../train/images`` as Roboflow writes it, ``val: valid/images``, a ``test:`` that is not
    there, names ``unripe, ripe, overripe`` with every box class 0), 96 x 64 images with one red
    rectangle each; the last valid image has no label file. Returns the yaml's path."""
    import cv2

    for split, n in (("train", n_train), ("valid", n_valid)):
        for i in range(n):
            rng = np.random.default_rng((0 if split == "train" else 50) + i)
            image = rng.integers(60, 120, size=(64, 96, 3), dtype=np.uint8)
            x1, y1 = 8 + 4 * i, 10 + 2 * i
            cv2.rectangle(image, (x1, y1), (x1 + 30, y1 + 24), (30, 30, 220), -1)
            (root / split / "images").mkdir(parents=True, exist_ok=True)
            (root / split / "labels").mkdir(parents=True, exist_ok=True)
            name = f"IMG_{i:04d}_jpg.rf.{split}"
            cv2.imwrite(str(root / split / "images" / f"{name}.jpg"), image)
            if split == "valid" and i == n - 1:
                continue
            cx, cy = (x1 + 15.5) / 96, (y1 + 12.5) / 64
            text = f"0 {cx:.6f} {cy:.6f} {31 / 96:.6f} {25 / 64:.6f}\n"
            (root / split / "labels" / f"{name}.txt").write_text(text)
    yaml_path = root / "data.yaml"
    yaml_path.write_text(
        yaml_text
        or "train: ../train/images\nval: valid/images\ntest: ../test/images\n\n"
        "nc: 3\nnames: ['unripe', 'ripe', 'overripe']\n"
    )
    return yaml_path


@pytest.fixture
def roboflow_export(tmp_path: Path) -> Path:
    """The folder of :func:`make_roboflow_export`."""
    return make_roboflow_export(tmp_path / "export").parent


def write_tiny_onnx(path: Path, meta) -> Path:
    """A one-node ONNX graph carrying ``meta`` (a runtime ``ModelMeta``): bundle and error
    tests need model files with metadata, not networks."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 8, 8])
    y = helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, 3, 8, 8])
    graph = helper.make_graph([helper.make_node("Identity", ["images"], ["out"])], "g", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    helper.set_model_props(model, meta.to_props())
    onnx.save(model, str(path))
    return path


@pytest.fixture(scope="session")
def tiny_onnx():
    """:func:`write_tiny_onnx`, for tests in other folders."""
    return write_tiny_onnx


def write_tiny_detector(path: Path, names: tuple[str, ...]) -> Path:
    """:func:`write_tiny_onnx` with 8 x 8 raw-head detector metadata naming classes ``names``."""
    from strawpick.runtime.onnx_meta import HeadMeta, ModelMeta

    meta = ModelMeta(
        kind="detector",
        input_width=8,
        input_height=8,
        output="raw",
        class_names=names,
        heads=(HeadMeta(((10.0, 14.0),), 8),),
        model_version="1.0",
    )
    return write_tiny_onnx(path, meta)


@pytest.fixture(scope="session")
def tiny_detector():
    """:func:`write_tiny_detector`, for tests in other folders."""
    return write_tiny_detector

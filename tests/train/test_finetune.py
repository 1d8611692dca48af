"""docs/finetune.md's flow on a small Roboflow-style export: check, fine-tune with a class map
and synthetic data mixed in, detect with the checkpoint, export, bundle."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from strawpick import cli
from strawpick.config import ConfigError
from strawpick.constants import OBSTACLE_CONFIDENCE
from strawpick.datasets import DetectionSet, read_dataset
from strawpick.runtime.calibration import save_extrinsic
from strawpick.train.detector.build import load_data, mix_in
from strawpick.train.detector.config import TrainConfig
from tests.conftest import make_roboflow_export


def test_mix_in_renumbers_by_name_and_refuses_unknown_classes(
    tmp_path: Path, synthetic: Path
) -> None:
    own = read_dataset(make_roboflow_export(tmp_path / "e"), class_map={"0": "ripe"})
    syn = read_dataset(synthetic)
    swapped = DetectionSet(syn.root, ("unripe", "ripe"), syn.samples, syn.splits)
    mixed = mix_in(own.subset("train"), swapped, None, seed=0)
    assert len(mixed.samples) == 4 + 4 and mixed.class_names == ("ripe", "unripe")
    added = mixed.samples[4:]
    assert all(Path(s.image).is_absolute() and Path(s.image).is_file() for s in added)
    for a, b in zip(added, syn.samples, strict=True):
        assert (a.classes == 1 - b.classes).all()  # by name, not by index
    two = mix_in(own.subset("train"), syn, 2, seed=0)
    assert len(two.samples) == 6
    flowers = DetectionSet(syn.root, ("ripe", "flower"), syn.samples, syn.splits)
    with pytest.raises(ConfigError, match=r"classes \['flower'\]"):
        mix_in(own.subset("train"), flowers, None, seed=0)


def test_load_data_mixes_train_only(tmp_path: Path, synthetic: Path, make_cfg: Callable) -> None:
    export = make_roboflow_export(tmp_path / "e")
    config = TrainConfig(
        cfg=make_cfg(tmp_path), data=export, class_map=("0=ripe",), mix_data=synthetic
    )
    train, valid, _ = load_data(config, 2)
    assert len(train.samples) == 8 and len(valid.samples) == 2
    counts = np.bincount(np.concatenate([s.classes for s in train.samples]), minlength=2)
    assert counts[0] >= 4 and counts[1] >= 1  # the export's ripe boxes and synthetic unripe


@pytest.mark.slow
def test_finetune_flow_from_an_export_to_a_bundle(
    tmp_path: Path, synthetic: Path, make_cfg: Callable, capsys: pytest.CaptureFixture
) -> None:
    export = make_roboflow_export(tmp_path / "export").parent
    assert cli.main(["data", "check", str(export), "--class-map", "0=ripe"]) == 0
    cfg = make_cfg(tmp_path, batch=2, subdivisions=1, burn_in=0, max_batches=6)
    run = tmp_path / "run"
    train = ["train", "detector", "--cfg", str(cfg), "--data", str(export / "data.yaml")]
    train += ["--class-map", "0=ripe", "--mix-data", str(synthetic), "--max-batches", "6"]
    train += ["--workers", "0", "--eval-every", "6", "--out", str(run)]
    assert cli.main(train) == 0
    err = capsys.readouterr().err
    assert "time estimate:" in err and "steps 2-4" in err and "2 steps left" in err
    for name in ("best.pt", "last.pt"):
        out = tmp_path / f"det-{name}"
        image = next((export / "valid" / "images").iterdir())
        args = ["detect", str(image), "--weights", str(run / name), "--out", str(out)]
        assert cli.main(args + ["--conf", "0.001"]) == 0
        report = json.loads((out / "detections.json").read_text())
        assert report["size"] == [96, 64]
        assert {d["class"] for d in report["images"][0]["detections"]} <= {"ripe", "unripe"}
    onnx = tmp_path / "det.onnx"
    export_args = ["export", "onnx", "detector", "--weights", str(run / "best.pt")]
    # a 6-step micro network keeps no box at 0.7: exported anyway, as the export allows
    assert cli.main([*export_args, "--out", str(onnx), "--allow-empty"]) == 0
    save_extrinsic(np.eye(4), tmp_path / "calib.yaml")
    bundle = ["export", "bundle", "--detector", str(onnx), "--out", str(tmp_path / "bundle")]
    capsys.readouterr()
    assert cli.main([*bundle, "--calibration", str(tmp_path / "calib.yaml")]) == 0
    assert (tmp_path / "bundle").is_dir()
    printed = capsys.readouterr().out
    assert "classes: picks class 0 'ripe'; obstacles: class 1 'unripe'" in printed
    assert f"thresholds: 'ripe' 0.7, 'unripe' {OBSTACLE_CONFIDENCE:.3g}" in printed

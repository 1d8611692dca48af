"""The training recipe end to end on the micro network: it learns, resumes exactly, saves
checkpoints loadable with weights_only, and refuses bad input before training."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from strawpick.config import ConfigError
from strawpick.datasets import DatasetError
from strawpick.models.cfg import CfgError, load_cfg
from strawpick.models.checkpoint import DETECTOR_TRAINING, FORMAT_VERSION
from strawpick.models.darknet import Darknet
from strawpick.models.weights import load_darknet_weights, save_darknet_weights
from strawpick.train.detector.config import TrainConfig
from strawpick.train.detector.trainer import train_detector

QUIET = {"progress": False, "tensorboard": False, "workers": 0}


@pytest.fixture
def config(make_cfg: Callable[..., Path]) -> Callable[..., TrainConfig]:
    """A TrainConfig on the micro network: batch 4 in 2 mini-batches, constant lr 0.001."""

    def build(tmp: Path, data: Path, **kw: object) -> TrainConfig:
        net = {"batch": 4, "subdivisions": 2, "learning_rate": 0.001, "burn_in": 30}
        net.update(kw.pop("net", {}))  # type: ignore[arg-type]
        cfg = make_cfg(tmp, policy="constant", max_batches=10, **net)
        return TrainConfig(cfg=cfg, data=data, out=tmp / "run", **{**QUIET, **kw})  # type: ignore[arg-type]

    return build


@pytest.mark.slow
def test_overfits_four_images(tmp_path: Path, synthetic: Path, config: Callable) -> None:
    cfg = config(
        tmp_path,
        synthetic,
        net={"subdivisions": 1},
        max_batches=300,
        augment=False,
        bn_momentum=0.1,
        eval_every=300,
        tensorboard=True,
    )
    result = train_detector(cfg)
    assert result.steps == 300
    assert result.metrics["ap50/ripe"] >= 0.9 and result.metrics["ap50/unripe"] >= 0.9
    out = result.out
    for name in (
        "best.pt",
        "last.pt",
        "best.weights",
        "last.weights",
        "config.yaml",
        "resolved.yaml",
        "log.csv",
        "eval.csv",
        "eval_best/pr_curves.png",
    ):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert len(rows) == 300 and float(rows[-1]["loss"]) < float(rows[0]["loss"])
    dets = json.loads((out / "eval_last" / "detections.json").read_text())
    assert {d["class"] for d in dets} == {"ripe", "unripe"}


def test_resume_continues_the_same_trajectory(
    tmp_path: Path, config: Callable, make_data: Callable
) -> None:
    data = make_data(tmp_path / "data", n=6, seed=1)
    base = config(
        tmp_path, data, max_batches=6, checkpoint_every=3, eval_every=100, multiscale=True
    )
    full = train_detector(replace(base, out=tmp_path / "full"))
    cut = replace(base, out=tmp_path / "cut")
    first = train_detector(cut, stop_after=5)  # interrupted after step 5, last.pt at step 3
    assert first.steps == 5
    with pytest.raises(ConfigError, match="--resume"):
        train_detector(cut)
    second = train_detector(replace(cut, resume=True))
    assert [r["step"] for r in second.history] == [4, 5, 6]
    for a, b in zip(full.history[3:], second.history, strict=True):
        assert a["step"] == b["step"] and (a["net_w"], a["net_h"]) == (b["net_w"], b["net_h"])
        for k in ("loss", "box", "obj", "cls"):
            assert a[k] == pytest.approx(b[k], rel=1e-5, abs=1e-6), (a["step"], k)
    for (name, p), q in zip(
        full.model.state_dict().items(), second.model.state_dict().values(), strict=True
    ):
        assert torch.allclose(p.float(), q.float(), atol=1e-5), name
    steps = [int(r["step"]) for r in csv.DictReader((tmp_path / "cut" / "log.csv").open())]
    assert steps == [1, 2, 3, 4, 5, 6]  # the interrupted run's rows after step 3 are replaced


def test_checkpoints_load_with_weights_only(
    tmp_path: Path, synthetic: Path, config: Callable
) -> None:
    result = train_detector(config(tmp_path, synthetic, max_batches=2, eval_every=2))
    state = torch.load(result.last, weights_only=True)
    assert state["format"] == DETECTOR_TRAINING and state["format_version"] == FORMAT_VERSION
    assert state["step"] == 2
    for key in ("model", "optimizer", "scheduler", "ema", "config", "data_hash", "cfg_text"):
        assert key in state
    model = Darknet(load_cfg(tmp_path / "micro.cfg"))
    model.load_state_dict(state["model"])
    darknet = Darknet(load_cfg(tmp_path / "micro.cfg"))
    load_darknet_weights(darknet, result.weights)  # the .weights beside it holds the EMA
    ema = state["ema"]["module"]
    conv = next(k for k in ema if k.endswith("conv.weight"))
    assert torch.equal(darknet.state_dict()[conv], ema[conv])


def test_transfer_from_partial_weights_with_freezing(
    tmp_path: Path, synthetic: Path, config: Callable, make_cfg: Callable
) -> None:
    donor = Darknet(load_cfg(make_cfg(tmp_path)))
    partial = save_darknet_weights(donor, tmp_path / "micro.conv.8", cutoff=8)
    cfg = config(tmp_path, synthetic, max_batches=2, weights=partial, freeze=True, eval_every=100)
    result = train_detector(cfg)
    trained, start = result.model.state_dict(), donor.state_dict()
    frozen = [k for k in start if k.startswith(("layers.0.", "layers.4.")) and "conv" in k]
    moving = [k for k in start if k.startswith("layers.17.") and "conv" in k]
    assert frozen and moving
    assert all(torch.equal(trained[k], start[k]) for k in frozen)
    assert any(not torch.equal(trained[k], start[k]) for k in moving)


def test_class_count_mismatches_fail_before_training(
    tmp_path: Path, synthetic: Path, make_cfg: Callable
) -> None:
    cfg = make_cfg(tmp_path)
    text = cfg.read_text()
    bad = tmp_path / "bad_filters.cfg"
    bad.write_text(text.replace("classes=2", "classes=3", 1))
    with pytest.raises(CfgError, match="filters"):
        train_detector(TrainConfig(cfg=bad, data=synthetic, out=tmp_path / "a", **QUIET))
    one = tmp_path / "one_class.cfg"
    one.write_text(text.replace("classes=2", "classes=1").replace("filters=21", "filters=18"))
    with pytest.raises(DatasetError, match="2 classes"):
        train_detector(TrainConfig(cfg=one, data=synthetic, out=tmp_path / "b", **QUIET))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_config_errors_name_the_field(tmp_path: Path, synthetic: Path, config: Callable) -> None:
    with pytest.raises(ConfigError, match="max_batches"):
        TrainConfig(cfg=tmp_path, data=synthetic, max_batches=10, epochs=2)
    with pytest.raises(ConfigError, match="width"):
        TrainConfig(cfg=tmp_path, data=synthetic, width=100)
    with pytest.raises(ConfigError, match="freeze"):
        TrainConfig(cfg=tmp_path, data=synthetic, freeze=True)
    bad = config(tmp_path, synthetic, net={"subdivisions": 3}, max_batches=1)
    with pytest.raises(ValueError, match="subdivisions=3"):
        train_detector(bad)
    assert not bad.out.exists()  # nothing written for a run that could not start


def test_cutoff_transfers_from_a_full_file_and_says_what_it_loaded(
    tmp_path: Path,
    synthetic: Path,
    config: Callable,
    make_cfg: Callable,
    capsys: pytest.CaptureFixture[str],
) -> None:
    donor = Darknet(load_cfg(make_cfg(tmp_path)))
    full = save_darknet_weights(donor, tmp_path / "donor.weights")  # every layer
    cfg = config(
        tmp_path, synthetic, max_batches=2, weights=full, cutoff=8, freeze=True, eval_every=100
    )
    result = train_detector(cfg)
    out, err = capsys.readouterr()
    held = 20 + 4 * sum(r.floats for r in donor.table[:8])
    size = full.stat().st_size
    assert f"start weights: loaded the first 8 layers ({held} of {size} bytes)" in out
    assert f"from {full}" in out and "bytes after layer 7 left unread" in out
    # the fixture's schedule (burn_in 30, 2 steps) cannot learn, and the trainer says so
    assert "warning: max_batches 2 <= burn_in 30" in err
    start, trained = donor.state_dict(), result.model.state_dict()
    loaded = [k for k in start if k.startswith(("layers.0.", "layers.4.")) and "conv" in k]
    assert loaded and all(torch.equal(trained[k], start[k]) for k in loaded)


def test_the_shipped_model_by_name_whole_or_its_first_29_layers(tmp_path: Path) -> None:
    from strawpick.models.zoo import cfg_path
    from strawpick.train.detector.build import load_network, load_start_weights

    cfg = cfg_path("yolov4-tiny-strawberry")
    name = "yolov4-tiny-strawberry.weights"
    _, whole, _ = load_network(cfg)
    n, line = load_start_weights(whole, TrainConfig(cfg=cfg, data=tmp_path, weights=Path(name)))
    assert n == len(whole.layers) and line.startswith(f"loaded the first {n} layers")
    assert "left unread" not in line and line.count("models/zoo/" + name) == 1
    _, backbone, _ = load_network(cfg)
    config = TrainConfig(cfg=cfg, data=tmp_path, weights=Path(name), cutoff=29)
    n, line = load_start_weights(backbone, config)
    assert n == 29 and "bytes after layer 28 left unread" in line
    assert f"layers 29..{len(backbone.layers) - 1} start from random weights" in line
    conv = "layers.27.conv.weight"
    assert torch.equal(backbone.state_dict()[conv], whole.state_dict()[conv])
    with pytest.raises(FileNotFoundError, match="shipped: yolov4-tiny-strawberry.weights"):
        load_start_weights(backbone, replace(config, weights=Path("nope.weights")))


def test_cpu_bf16_and_channels_last_follow_the_fp32_trajectory(
    tmp_path: Path, synthetic: Path, config: Callable
) -> None:
    """bfloat16 autocast (loss in fp32) and NHWC train the same network: the first step's loss
    within 2% of fp32's, the run's losses close, the saved weights fp32."""
    runs = {}
    for name, kw in (("fp32", {}), ("bf16", {"cpu_bf16": True, "channels_last": True})):
        (tmp_path / name).mkdir()
        cfg = config(tmp_path / name, synthetic, max_batches=6, eval_at_end=False, **kw)
        result = train_detector(cfg)
        runs[name] = [float(r["loss"]) for r in csv.DictReader((result.out / "log.csv").open())]
        state = torch.load(result.out / "last.pt", weights_only=True)
        weights = state.get("model", state)
        assert all(t.dtype == torch.float32 for t in weights.values() if t.is_floating_point())
    fp32, bf16 = runs["fp32"], runs["bf16"]
    assert len(fp32) == len(bf16) == 6
    assert abs(bf16[0] - fp32[0]) <= 0.02 * fp32[0]
    assert max(abs(a - b) / a for a, b in zip(fp32, bf16, strict=True)) < 0.15

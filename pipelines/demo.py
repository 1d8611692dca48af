"""``strawpick demo``: the whole loop in one command, from simulated data to simulated picking.

    data       synthesise a labelled dataset in the simulator (detection boxes, re-ID crops)
    detector   fine-tune the shipped yolov4-tiny-strawberry (``models/zoo``) for a fixed number
               of steps (``--from-scratch``: random weights), AP@0.5 before and after
    descriptor train the Deep SORT appearance descriptor for a fixed number of epochs
    export     both networks to ONNX, verified against torch, and the deployment bundle
    sim        the simulated picking evaluation with oracle perception, with the demo's own
               models, and with the models the project ships (``models/zoo``; ``--no-shipped``)
    report     one Markdown report (``report.md`` + ``summary.json``) in ``--out``

This module composes every layer (it lives in ``pipelines/``, outside the core package), so
every other strawpick package is imported inside the functions that use it:
``import strawpick.pipelines.demo`` stays as light as the core. Every stage is a call of the
owning package's public function; the demo adds only the plan (how much of each stage a
``budget`` buys), the held-out split, the order and the report. Training length is a number
of steps computed from the budget, never a wall-clock limit, so the same config gives the same
run. Each stage can start from an existing artifact (``--dataset``, ``--detector-weights``,
``--detector-onnx``, ``--descriptor-weights``, ``--descriptor-onnx``).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from strawpick.cli import Command
from strawpick.config import ConfigError, check_range, save_yaml, spec, to_mapping
from strawpick.constants import DETECTION_CONFIDENCE
from strawpick.options import add_options, values_of
from strawpick.pipelines.demo_export import shipped_bundle, stage_export

METHODS_DEFAULT = ("direct", "look_once", "hybrid", "hybrid_plus")  # all four


@dataclass(frozen=True)
class DemoConfig:
    """What ``strawpick demo`` runs; saved as ``demo_config.yaml`` beside its outputs.

    The ``*_base`` counts are those of ``budget`` 1 (2-5 minutes on 2 CPU cores); every
    count is scaled by ``budget`` and rounded, with a floor of one (see :meth:`plan`).
    """

    out: Path = spec(Path("runs/demo"), help="a new (or empty) folder")
    budget: float = spec(1.0, lo=0.001, hi=10_000.0, help="scales images, steps, episodes")
    seed: int = spec(0, help="data, training and evaluation seed")
    images_base: int = spec(160, lo=1, help="synthetic detection images")
    sequences_base: int = spec(2, lo=0, help="MOT sequences (more re-ID crops over time)")
    sequence_frames: int = spec(30, lo=2, hi=100_000)
    valid_fraction: float = spec(0.2, lo=0.0, hi=0.9, help="scenes held out for AP@0.5")
    cfg: str = "yolov4-tiny-strawberry"
    net_size: int = spec(
        256, lo=64, hi=1024, unit="px", help="detector input (training, export), multiple of 32"
    )
    batch: int = spec(8, lo=1, hi=1024, help="images per optimiser step")
    detector_steps_base: int = spec(60, lo=1, help="optimiser steps (darknet iterations)")
    learning_rate: float | None = spec(
        None,
        lo=0.0,
        hi=1.0,
        help="after a burn-in of 1/5 of the steps (None: 0.0001 fine-tuning, 0.001 from scratch)",
    )
    from_shipped: bool = spec(
        True, help="start from the shipped detector weights (a team fine-tunes)"
    )
    descriptor_epochs_base: int = spec(4, lo=1)
    descriptor_steps_base: int = spec(40, lo=1, help="P x K batches per descriptor epoch")
    descriptor_input: int = spec(32, lo=16, hi=1024, unit="px", help="square crops (the zoo's)")
    descriptor_width: int = spec(8, lo=4, hi=256, help="channels of the first stage (the zoo's)")
    descriptor_activation: Literal["elu", "relu"] = "relu"  # the zoo's (DescriptorConfig)
    kappa_init: float = spec(10.0, lo=1e-3, hi=100.0, help="cosine softmax start (the zoo's)")
    identities_per_batch: int = spec(8, lo=1, hi=4096, help="P of the P x K batches")
    crops_per_identity: int = spec(4, lo=1, hi=1024, help="K of the P x K batches")
    suite: str = spec("smoke", help="simulation suite name or YAML")
    methods: tuple[str, ...] = METHODS_DEFAULT
    episodes_base: int = spec(6, lo=1, help="episodes per method and perception")
    workers: int = spec(1, lo=1, hi=256, help="simulation worker processes")
    threads: int = spec(2, lo=1, hi=256, help="torch CPU threads")
    conf_threshold: float = spec(
        DETECTION_CONFIDENCE, lo=0.0, hi=1.0, help="runtime detector confidence"
    )
    dataset: Path | None = spec(None, help="a `strawpick data synth` folder: no synthesis")
    detector_weights: Path | None = spec(None, help=".pt or darknet .weights: no training")
    detector_onnx: Path | None = spec(None, help="an exported detector: no training/export")
    descriptor_weights: Path | None = spec(None, help="descriptor .pt: no training")
    descriptor_onnx: Path | None = spec(None, help="an exported descriptor")
    shipped: bool = spec(True, help="also evaluate the shipped models (models/zoo)")
    figures: bool = spec(True, help="simulation PNG figures")
    progress: bool = spec(True, help="progress bars")

    def __post_init__(self) -> None:
        check_range(self)
        if self.net_size % 32:
            raise ConfigError(f"DemoConfig.net_size = {self.net_size} must be a multiple of 32")
        from strawpick.runtime.picking_config import METHODS

        if not self.methods or any(m not in METHODS for m in self.methods):
            raise ConfigError(f"DemoConfig.methods = {self.methods}: choose among {METHODS}")
        from strawpick.models.zoo import SHIPPED_CFG, resolve_cfg

        trains = self.detector_weights is None and self.detector_onnx is None
        if self.from_shipped and trains and self.cfg != SHIPPED_CFG:
            try:
                same = resolve_cfg(self.cfg).read_bytes() == resolve_cfg(SHIPPED_CFG).read_bytes()
            except FileNotFoundError:
                same = False
            if not same:
                raise ConfigError(
                    f"DemoConfig.from_shipped: the shipped weights are {SHIPPED_CFG}'s, not "
                    f"{self.cfg}'s (set from_shipped false to train it from scratch)"
                )
        for a, b in (
            ("detector_weights", "detector_onnx"),
            ("descriptor_weights", "descriptor_onnx"),
        ):
            if getattr(self, a) is not None and getattr(self, b) is not None:
                raise ConfigError(f"DemoConfig: give {a} or {b}, not both")

    def detector_learning_rate(self) -> float:
        """``learning_rate``, else 0.0001 to fine-tune the shipped weights (0.001 from them
        lost 12 points of unripe AP in 60 steps; docs/demo.md) and 0.001 from scratch."""
        if self.learning_rate is not None:
            return self.learning_rate
        return 0.0001 if self.from_shipped else 0.001

    def scaled(self, base: int, floor: int = 1) -> int:
        return max(floor, int(round(base * self.budget)))

    def plan(self) -> dict[str, int]:
        """The counts this budget buys (deterministic: the same config, the same run)."""
        return {
            "images": self.scaled(self.images_base, 4),
            "sequences": self.scaled(self.sequences_base, 1 if self.sequences_base else 0),
            "detector_steps": self.scaled(self.detector_steps_base),
            "descriptor_epochs": self.scaled(self.descriptor_epochs_base),
            "descriptor_steps_per_epoch": self.scaled(self.descriptor_steps_base),
            "episodes": self.scaled(self.episodes_base),
        }


Log = Callable[[str], None]


def _stage_data(cfg: DemoConfig, out: Path, log: Log) -> dict[str, Any]:
    """Synthesise the dataset (or take ``cfg.dataset``) and hold out whole scenes for AP."""
    from strawpick.datasets import read_dataset

    if cfg.dataset is not None:
        root = Path(cfg.dataset)
        if not (root / "detection" / "yolo").is_dir():
            raise FileNotFoundError(f"{root}: no detection/yolo inside (a `data synth` folder?)")
        info: dict[str, Any] = {"source": f"given: {root}"}
    else:
        from strawpick.sim_eval.synth import SynthConfig, synthesise

        plan = cfg.plan()
        synth = SynthConfig(
            images=plan["images"],
            seed=cfg.seed,
            sequences=plan["sequences"],
            sequence_frames=cfg.sequence_frames,
        )
        root = out / "data"
        log(f"synthesising {synth.images} images and {synth.sequences} sequences into {root}")
        info = {"source": "synthesised", **synthesise(synth, root, cfg.progress)}
        hold_out_scenes(read_dataset(root / "detection" / "yolo"), cfg.valid_fraction, cfg.seed)
    ds = read_dataset(root / "detection" / "yolo")
    info.update(
        root=str(root),
        images=len(ds.samples),
        boxes=int(sum(len(s.boxes_xyxy) for s in ds.samples)),
        train_images=len(ds.splits.get("train", ())) or len(ds.samples),
        valid_images=len(ds.splits.get("valid", ())),
        held_out="valid" in ds.splits,
    )
    return info


def hold_out_scenes(ds: Any, fraction: float, seed: int) -> Any:
    """Write train.txt / valid.txt holding out whole scenes (images named ``SCENE_FRAME.jpg``,
    as the synthesiser names them; any other name is a scene of its own), so that no frame of a
    validation scene is trained on. Returns the split DetectionSet."""
    from strawpick.datasets import DetectionSet
    from strawpick.datasets.split import write_split

    groups = sorted({Path(s.image).stem.rsplit("_", 1)[0] for s in ds.samples})
    n_valid = int(round(fraction * len(groups)))
    if fraction > 0 and len(groups) >= 2:
        n_valid = min(max(n_valid, 1), len(groups) - 1)
    order = np.random.default_rng([seed, 0x5C3E]).permutation(len(groups))
    valid_groups = {groups[i] for i in order[:n_valid]}
    images = sorted(s.image for s in ds.samples)
    scene = {p: Path(p).stem.rsplit("_", 1)[0] for p in images}
    valid = tuple(p for p in images if scene[p] in valid_groups)
    train = tuple(p for p in images if scene[p] not in valid_groups)
    split = DetectionSet(ds.root, ds.class_names, ds.samples, {"train": train, "valid": valid})
    write_split(split, "yolo", overwrite=True)
    return split


def _stage_detector(cfg: DemoConfig, out: Path, data: dict[str, Any], log: Log) -> dict[str, Any]:
    """Train for ``plan()['detector_steps']`` steps (or take ``cfg.detector_weights``)."""
    from strawpick.models.zoo import SHIPPED_WEIGHTS, resolve_cfg

    cfg_file = resolve_cfg(cfg.cfg)
    if cfg.detector_weights is not None:
        return {"source": f"given: {cfg.detector_weights}", "weights": str(cfg.detector_weights)}
    start = SHIPPED_WEIGHTS if cfg.from_shipped else None
    from strawpick.train.detector.config import TrainConfig
    from strawpick.train.detector.trainer import train_detector

    steps = cfg.plan()["detector_steps"]
    train = TrainConfig(
        cfg=cfg_file,
        data=Path(data["root"]) / "detection" / "yolo",
        out=out / "detector",
        weights=start,
        max_batches=steps,
        seed=cfg.seed,
        batch=cfg.batch,
        subdivisions=1,
        width=cfg.net_size,
        height=cfg.net_size,
        learning_rate=cfg.detector_learning_rate(),
        burn_in=steps // 5,
        policy="cosine",
        multiscale=False,
        workers=0,
        eval_every=steps + 1,  # evaluated once, below, on the held-out scenes
        eval_at_end=False,
        checkpoint_every=steps,
        tensorboard=False,
        progress=cfg.progress,
    )
    how = f"from {start.name}" if start is not None else "from scratch"
    log(f"training {cfg_file.name} {how}: {steps} steps of {cfg.batch} images at {cfg.net_size} px")
    result = train_detector(train)
    losses = [h["loss"] for h in result.history]
    tenth = max(1, len(losses) // 10)  # a step's loss is noisy: means of the first/last tenth
    return {
        "source": "trained",
        "start": str(start) if start is not None else None,
        "weights": str(result.last),
        "darknet_weights": str(result.weights),
        "steps": result.steps,
        "learning_rate": cfg.detector_learning_rate(),
        "net_size": cfg.net_size,
        "batch": cfg.batch,
        "first_loss": float(np.mean(losses[:tenth])),
        "last_loss": float(np.mean(losses[-tenth:])),
        "loss_window": tenth,
        "seconds_per_step": float(np.mean([cfg.batch / h["images_per_s"] for h in result.history])),
    }


def _stage_evaluation(
    cfg: DemoConfig, out: Path, data: dict[str, Any], det: dict[str, Any]
) -> dict:
    """AP@0.5 per class on the held-out scenes (all images when the dataset has no split), of
    the trained detector and, when it was fine-tuned, of the weights it started from."""
    from dataclasses import replace

    from strawpick.models.zoo import resolve_cfg
    from strawpick.train.detector.config import EvalConfig
    from strawpick.train.detector.evaluate import eval_detector

    ev = EvalConfig(
        cfg=resolve_cfg(cfg.cfg),
        weights=Path(det["weights"]),
        data=Path(data["root"]) / "detection" / "yolo",
        out=out / "detector_eval",
        split="valid",
        width=cfg.net_size,
        height=cfg.net_size,
        confusion_conf=cfg.conf_threshold,
    )
    result, paths = eval_detector(ev)
    before: dict[str, Any] = {}
    if det.get("start"):
        start_ev = replace(ev, weights=Path(det["start"]), out=out / "detector_eval_start")
        start_result, _ = eval_detector(start_ev)
        before = {
            "start_weights": det["start"],
            "ap50_start": {
                n: float(a)
                for n, a in zip(start_result.class_names, start_result.ap50, strict=True)
            },
            "map50_start": float(start_result.map50),
        }
    return {
        **before,
        "split": "valid" if data["held_out"] else "all (no held-out split)",
        "ap50": {n: float(a) for n, a in zip(result.class_names, result.ap50, strict=True)},
        "map50": float(result.map50),
        "map50_95": float(result.map50_95),
        "confusion": result.confusion.tolist(),
        "files": {k: str(v) for k, v in paths.items()},
    }


def _stage_descriptor(cfg: DemoConfig, out: Path, data: dict[str, Any], log: Log) -> dict:
    """Train the descriptor for ``plan()['descriptor_epochs']`` epochs on the re-ID crops."""
    if cfg.descriptor_weights is not None:
        return {
            "source": f"given: {cfg.descriptor_weights}",
            "weights": str(cfg.descriptor_weights),
        }
    from strawpick.models.descriptor import DescriptorConfig
    from strawpick.train.reid.trainer import ReidTrainConfig, train_reid

    size = cfg.descriptor_input
    reid = ReidTrainConfig(
        data=Path(data["root"]) / "reid",
        out=out / "descriptor",
        epochs=cfg.plan()["descriptor_epochs"],
        steps_per_epoch=cfg.plan()["descriptor_steps_per_epoch"],
        identities_per_batch=cfg.identities_per_batch,
        crops_per_identity=cfg.crops_per_identity,
        kappa_init=cfg.kappa_init,
        descriptor=DescriptorConfig(
            input_hw=(size, size),
            width=cfg.descriptor_width,
            activation=cfg.descriptor_activation,
        ),
        seed=cfg.seed,
        tensorboard=False,
        progress=cfg.progress,
    )
    log(f"training the descriptor: {reid.epochs} epochs on {reid.data}")
    result = train_reid(reid)
    last = result.history[-1]
    return {
        "source": "trained",
        "weights": str(result.best),
        "epochs": int(last["epoch"]),
        **{k: float(last[k]) for k in ("loss", "train_acc", "rank1", "rank5", "mAP")},
    }


def _stage_sim(
    cfg: DemoConfig, out: Path, perception: str, bundle: str | None, label: str | None = None
) -> dict:
    """The suite with ``perception`` for every method into ``sim/<label>``; the runner's
    report, summarised."""
    from strawpick.sim_eval.runner import evaluate

    folder = out / "sim" / (label or perception)
    ev = evaluate(
        cfg.suite,
        cfg.methods,
        perception,
        folder,
        episodes=cfg.plan()["episodes"],
        workers=cfg.workers,
        model=bundle,
        figures=cfg.figures,
        progress=cfg.progress,
    )
    return {
        "dir": str(folder),
        "crashed": ev.crashed,
        "report": ev.report,
        "figures": sorted(p.name for p in folder.glob("*.png")),
    }


@dataclass(frozen=True)
class DemoResult:
    out: Path
    report: Path
    summary: dict[str, Any]


class _Stages:
    """Runs the stages in order, printing progress and recording each one's wall time."""

    def __init__(self, names: list[str], timings: dict[str, float], log: Log) -> None:
        self.names, self.timings, self.log = names, timings, log
        self.t0 = time.perf_counter()

    def run(self, name: str, fn: Callable[[], Any]) -> Any:
        k = self.names.index(name) + 1
        elapsed = time.perf_counter() - self.t0
        self.log(f"[demo {k}/{len(self.names)} at {elapsed:5.0f} s] {name}")
        t = time.perf_counter()
        value = fn()
        self.timings[name] = round(time.perf_counter() - t, 2)
        self.log(f"[demo {k}/{len(self.names)}] {name}: done in {self.timings[name]:.1f} s")
        return value


def _new_folder(path: Path) -> Path:
    path = Path(path)
    if path.exists() and any(path.iterdir()):
        raise FileExistsError(f"{path}: output folder exists and is not empty; choose a new one")
    path.mkdir(parents=True, exist_ok=True)
    return path


def _machine() -> dict[str, Any]:
    return {"cpus": os.cpu_count(), "load_average": [round(v, 2) for v in os.getloadavg()]}


def preload_torch_stack() -> None:
    """Import the training and export modules before the simulator renders anything.

    torch._dynamo (imported by torchvision.ops and the ONNX exporter) loads triton, whose
    bundled LLVM crashes the process (a segfault at import) once MuJoCo's EGL renderer has
    loaded Mesa's; in the other order both work, so the demo imports torch's side first.
    """
    import strawpick.export.pipeline  # noqa: F401
    import strawpick.train.detector.evaluate  # noqa: F401
    import strawpick.train.detector.trainer  # noqa: F401


def run_demo(cfg: DemoConfig, log: Log = print) -> DemoResult:
    """Run every stage as ``cfg`` says into the new folder ``cfg.out``; write ``report.md``
    and ``summary.json`` there and return them."""
    import torch

    preload_torch_stack()
    out = _new_folder(cfg.out)
    save_yaml(cfg, out / "demo_config.yaml")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        return _run_stages(cfg, out, log)
    finally:
        torch.set_num_threads(threads)  # a library call leaves the process as it found it


def _run_stages(cfg: DemoConfig, out: Path, log: Log) -> DemoResult:
    need_data = cfg.detector_onnx is None or cfg.descriptor_onnx is None
    names = ["data"] if need_data else []
    names += ["detector", "evaluation"] if cfg.detector_onnx is None else []
    names += ["descriptor"] if cfg.descriptor_onnx is None else []
    names += ["export", "sim oracle", "sim model"] + (["sim shipped"] if cfg.shipped else [])
    summary: dict[str, Any] = {
        "config": to_mapping(cfg),
        "plan": cfg.plan(),
        "machine_before": _machine(),
        "timings_s": {},
    }
    stages = _Stages(names, summary["timings_s"], log)
    data = stages.run("data", lambda: _stage_data(cfg, out, log)) if need_data else None
    det = desc = None
    if cfg.detector_onnx is None:
        assert data is not None
        det = stages.run("detector", lambda: _stage_detector(cfg, out, data, log))
        summary["evaluation"] = stages.run(
            "evaluation", lambda: _stage_evaluation(cfg, out, data, det)
        )
    if cfg.descriptor_onnx is None:
        assert data is not None
        desc = stages.run("descriptor", lambda: _stage_descriptor(cfg, out, data, log))
    summary.update(dataset=data, detector=det, descriptor=desc)
    export = stages.run("export", lambda: stage_export(cfg, out, data, det, desc, log))
    summary["export"] = export
    summary["sim"] = {
        "oracle": stages.run("sim oracle", lambda: _stage_sim(cfg, out, "oracle", None)),
        "model": stages.run("sim model", lambda: _stage_sim(cfg, out, "model", export["bundle"])),
    }
    if cfg.shipped:
        export["shipped_bundle"] = shipped_bundle(cfg, out)
        summary["sim"]["shipped"] = stages.run(
            "sim shipped",
            lambda: _stage_sim(cfg, out, "model", export["shipped_bundle"], "shipped"),
        )
    summary["timings_s"]["total"] = round(time.perf_counter() - stages.t0, 2)
    summary["machine_after"] = _machine()
    from strawpick.pipelines.demo_report import write_report

    report = write_report(summary, out)
    return DemoResult(out, report, summary)


#: DemoConfig fields given on the command line; a flag not given keeps the --config YAML's value
FLAGS = (
    "budget",
    "seed",
    "suite",
    "net_size",
    "workers",
    "threads",
    "conf_threshold",
    "dataset",
    "detector_weights",
    "detector_onnx",
    "descriptor_weights",
    "descriptor_onnx",
    "from_shipped",
    "shipped",
    "figures",
    "progress",
)
#: options named differently from their DemoConfig field
RENAMED = {"conf_threshold": "--conf", "from_shipped": "--from-scratch", "progress": "--quiet"}


def _configure(p: argparse.ArgumentParser) -> None:
    add_options(p, DemoConfig, ("out",))  # always given: the flag's value over the YAML's
    add_options(p, DemoConfig, FLAGS, flags=RENAMED, given_only=True)
    p.add_argument(
        "--methods",
        help="comma-separated picking methods (default: " + ",".join(METHODS_DEFAULT) + ")",
    )
    p.add_argument("--config", type=Path, help="YAML of DemoConfig fields (flags override)")


def demo_config(args: argparse.Namespace) -> DemoConfig:
    """The DemoConfig of the command line (a --config YAML below the flags)."""
    from strawpick.config import from_mapping, load_yaml, overlay

    base = to_mapping(load_yaml(DemoConfig, args.config)) if args.config else {}
    values = values_of(args, ("out", *FLAGS))
    if args.methods:
        values["methods"] = [m.strip() for m in args.methods.split(",") if m.strip()]
    values = {k: str(v) if isinstance(v, Path) else v for k, v in values.items()}
    return from_mapping(DemoConfig, overlay(base, values), str(args.config or "command line"))


def _run(args: argparse.Namespace) -> int:
    cfg = demo_config(args)
    result = run_demo(cfg)
    print(f"strawpick demo: report at {result.report} (summary {result.out / 'summary.json'})")
    return 0


DEMO = Command(_configure, _run)

"""The YOLOv4 training recipe: :func:`train_detector` and its explicit loop.

    run = setup(config)                      # network, weights, data, optimiser, resume
    while run.step < run.max_steps:
        train_one_epoch(run)                 # steps; evaluate / checkpoint every N steps
    finish(run)                              # last evaluation, checkpoints, .weights

One optimiser step is darknet's iteration: ``batch`` images in ``subdivisions`` mini-batches
whose gradients accumulate (split over DDP processes, see :mod:`strawpick.train.data`); the
loss of every mini-batch is divided by ``batch`` so that torch's SGD is darknet's update (see
:mod:`strawpick.train.schedule`).
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from strawpick.atomic import remove_stale_partials
from strawpick.config import ConfigError, save_yaml, to_mapping
from strawpick.datasets.anchors import box_sizes, unowned_warning
from strawpick.datasets.torch_dataset import DetectionTorchDataset
from strawpick.datasets.types import DetectionSet
from strawpick.errors import Interrupted
from strawpick.models.cfg import DarknetCfg
from strawpick.models.checkpoint import (
    DETECTOR_TRAINING,
    CheckpointError,
    partner_intact,
    read_checkpoint_of,
    write_checkpoint_pair,
)
from strawpick.models.darknet import Darknet
from strawpick.models.weights import WeightsHeader, darknet_weights_bytes, save_darknet_weights
from strawpick.train.data import StepBatchSampler, StreamSpec, step_loader
from strawpick.train.detector import build
from strawpick.train.detector.config import TrainConfig, resolve_out
from strawpick.train.detector.evaluate import evaluate, write_eval_outputs
from strawpick.train.distributed import (
    DistInfo,
    all_reduce_sum,
    barrier,
    broadcast_buffers,
    init_distributed,
)
from strawpick.train.ema import ModelEMA
from strawpick.train.run_log import RunLog
from strawpick.train.schedule import LrSchedule, make_optimizer, schedule_warnings, set_lr
from strawpick.train.yolo_loss import YoloLoss


@dataclass
class RunResult:
    """What a run leaves: its folder, checkpoints, metrics, this process's loss history and
    the trained (unwrapped) network."""

    out: Path
    steps: int
    last: Path
    best: Path | None
    weights: Path
    metrics: dict[str, float]
    history: list[dict[str, float]]
    model: nn.Module = field(repr=False)


@dataclass(kw_only=True)
class Run:
    """The state of a training run (mutable: the loop advances ``step``)."""

    config: TrainConfig
    cfg: DarknetCfg
    info: DistInfo
    model: Darknet
    net: nn.Module  # the model, wrapped in DDP when several processes train
    loss_fn: YoloLoss
    optimizer: torch.optim.SGD
    schedule: LrSchedule
    scaler: torch.amp.GradScaler
    ema: ModelEMA | None
    spec: StreamSpec
    train_tds: DetectionTorchDataset
    valid_tds: DetectionTorchDataset
    net_wh: tuple[int, int]
    random: float
    max_steps: int
    data_hash: str
    out: Path
    amp: bool
    step: int = 0
    best_map: float = -1.0
    metrics: dict[str, float] = field(default_factory=dict)
    history: list[dict[str, float]] = field(default_factory=list)
    log: RunLog | None = None
    batches: Iterator[tuple[torch.Tensor, torch.Tensor]] | None = None  # the run's loader
    interrupted: bool = False  # Ctrl-C seen: checkpoint at the end of this step and stop

    @property
    def eval_model(self) -> Darknet:
        """The weights evaluated and saved: the moving average when there is one."""
        return cast(Darknet, self.ema.module) if self.ema is not None else self.model


def _max_steps(config: TrainConfig, cfg: DarknetCfg, spec: StreamSpec) -> int:
    if config.max_batches is not None:
        return config.max_batches
    if config.epochs is not None:
        return config.epochs * spec.steps_per_epoch()
    if cfg.net.max_batches > 0:
        return cfg.net.max_batches
    raise ConfigError(f"{config.cfg}: max_batches=0 in [net]; give --max-batches or --epochs")


def _schedule(config: TrainConfig, cfg: DarknetCfg, max_steps: int) -> LrSchedule:
    net = cfg.net
    return LrSchedule(
        learning_rate=net.learning_rate if config.learning_rate is None else config.learning_rate,
        burn_in=net.burn_in if config.burn_in is None else config.burn_in,
        power=net.power,
        policy=net.policy if config.policy == "cfg" else config.policy,
        steps=net.steps,
        scales=net.scales,
        max_batches=max_steps,
        lr_min=config.lr_min,
        sgdr_cycle=config.sgdr_cycle,
        sgdr_mult=config.sgdr_mult,
    )


def setup(config: TrainConfig) -> Run:
    """Build everything and check every input before the first step (see :mod:`build`)."""
    info = init_distributed(config.device)
    build.seed_everything(config.seed)
    cfg, model, n_classes = build.load_network(config.cfg)
    train_ds, valid_ds, data_hash = build.load_data(config, n_classes)
    if not config.resume and (Path(config.out) / "last.pt").exists():
        raise ConfigError(
            f"{config.out}/last.pt exists: pass --resume to continue it or another --out"
        )
    net_wh = (config.width or cfg.net.width, config.height or cfg.net.height)
    batch = config.batch or cfg.net.batch
    spec = StreamSpec(
        len(train_ds.samples),
        batch,
        config.subdivisions or cfg.net.subdivisions,
        info.world,
        info.rank,
        config.seed,
    )
    max_steps = _max_steps(config, cfg, spec)
    random = max(getattr(b, "random", 0.0) for b in cfg.yolo_layers)
    if config.multiscale is not None:
        random = (random or 1.0) if config.multiscale else 0.0
    _, loaded = build.load_start_weights(model, config)
    schedule = _schedule(config, cfg, max_steps)
    warnings = schedule_warnings(
        schedule, max_steps, spec.batch, spec.subdivisions, spec.n_images, cfg.net.batch
    )
    warnings += _anchor_warnings(cfg, train_ds, net_wh)
    if config.bn_momentum is not None:
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.momentum = config.bn_momentum
    model.to(info.device)
    if config.channels_last:
        model.to(memory_format=torch.channels_last)
    out = resolve_out(config.out)  # created only once every input has been checked
    ddp = info.world > 1
    net: nn.Module = DistributedDataParallel(model) if ddp else model
    amp = config.amp and info.device.type == "cuda"
    run = Run(
        config=config,
        cfg=cfg,
        info=info,
        model=model,
        net=net,
        loss_fn=YoloLoss(model.heads, config.scale_cls),
        optimizer=make_optimizer(model, cfg.net.momentum, cfg.net.decay),
        schedule=schedule,
        scaler=torch.amp.GradScaler("cuda", enabled=amp),
        ema=ModelEMA(model, config.ema_decay) if config.ema else None,
        spec=spec,
        train_tds=build.train_dataset(train_ds, cfg, config, net_wh),
        valid_tds=build.eval_dataset(valid_ds, cfg, net_wh),
        net_wh=net_wh,
        random=random,
        max_steps=max_steps,
        data_hash=data_hash,
        out=out,
        amp=amp,
    )
    if config.resume:
        resume(run, out / "last.pt")
    if info.is_main:
        print(f"start weights: {loaded}")
        for line in warnings:
            print(f"warning: {line}", file=sys.stderr)
        save_yaml(config, out / "config.yaml")
        save_yaml(_resolved(run), out / "resolved.yaml")
        run.log = RunLog(out, max_steps, run.step, config.tensorboard, config.progress)
    return run


def _anchor_warnings(cfg: DarknetCfg, train_ds: DetectionSet, net_wh: tuple[int, int]) -> list[str]:
    """A warning when many training boxes have a best anchor that no [yolo] layer owns."""
    heads = [y for y in cfg.yolo_layers if y.iou_thresh >= 1.0]
    if not heads or len(heads) != len(cfg.yolo_layers):
        return []  # iou_thresh < 1 gives such truths to other anchors too
    anchors = np.asarray(cfg.yolo_layers[0].anchors, float)
    sizes = box_sizes(train_ds, *net_wh)
    line = unowned_warning(sizes, anchors, [tuple(y.mask) for y in cfg.yolo_layers])
    return [f"at {net_wh[0]}x{net_wh[1]}, {line}"] if line else []


def _resolved(run: Run) -> dict[str, Any]:
    return {
        "net_wh": list(run.net_wh),
        "batch": run.spec.batch,
        "subdivisions": run.spec.subdivisions,
        "processes": run.info.world,
        "max_steps": run.max_steps,
        "multiscale_random": run.random,
        "schedule": to_mapping(asdict(run.schedule)),
        "momentum": run.cfg.net.momentum,
        "decay": run.cfg.net.decay,
        "amp": run.amp,
        "data_hash": run.data_hash,
    }


def train_step(run: Run, minibatches: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """One darknet iteration; returns this process's (box, obj, cls, darknet cost) sums."""
    lr = run.schedule.rate(run.step)
    set_lr(run.optimizer, lr)
    run.optimizer.zero_grad(set_to_none=True)
    sums = torch.zeros(4, dtype=torch.float64)
    scale = run.info.world / run.spec.batch  # DDP averages over processes: x world
    for k, (images, targets) in enumerate(minibatches):
        last = k == len(minibatches) - 1
        sync: contextlib.AbstractContextManager = contextlib.nullcontext()
        if isinstance(run.net, DistributedDataParallel) and not last:
            sync = run.net.no_sync()
        with sync:
            images = images.to(run.info.device, non_blocking=True)
            net_wh = (images.shape[3], images.shape[2])
            if run.config.channels_last:
                images = images.contiguous(memory_format=torch.channels_last)
            bf16 = run.config.cpu_bf16 and run.info.device.type == "cpu"
            dtype = torch.bfloat16 if bf16 else torch.float16
            with torch.autocast(run.info.device.type, dtype, enabled=run.amp or bf16):
                outputs = run.net(images)
            if bf16:  # the darknet loss (and its deltas) in fp32
                outputs = [o.float() for o in outputs]
            loss = run.loss_fn(outputs, targets.to(run.info.device), net_wh)
            run.scaler.scale(loss.total * scale).backward()
        parts = torch.stack([loss.box, loss.obj, loss.cls, loss.darknet_cost])
        sums += parts.detach().double().cpu()
    run.scaler.step(run.optimizer)
    run.scaler.update()
    if run.ema is not None:
        run.ema.update(run.model)
    return sums


ESTIMATE_AFTER = 4  # steps of this session: the first (loader start-up) is left out


def time_estimate(run: Run) -> str:
    """The run's remaining time from the steps timed so far (all but the first of this
    session), without evaluations."""
    timed = run.history[1:ESTIMATE_AFTER]
    per_step = sum(run.spec.batch / r["images_per_s"] for r in timed) / len(timed)
    left = run.max_steps - run.step
    return (
        f"time estimate: {per_step:.2f} s a step ({run.spec.batch / per_step:.1f} images/s, "
        f"steps {timed[0]['step']}-{timed[-1]['step']}), {left} steps left: about "
        f"{_duration(per_step * left)} plus evaluations"
    )


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def train_one_epoch(run: Run, stop_after: int | None = None) -> None:
    """Train from ``run.step`` to the end of its epoch (or ``max_steps``)."""
    spe = run.spec.steps_per_epoch()
    epoch = run.step // spe
    stop = min((epoch + 1) * spe, run.max_steps)
    if run.batches is None:  # one loader for the whole run: the workers start once
        sampler = StepBatchSampler(
            run.spec, run.step, run.max_steps, run.net_wh, run.max_steps, run.random
        )
        run.batches = iter(step_loader(run.train_tds, sampler, run.config.workers))
    batches = run.batches
    run.model.train()
    while run.step < stop:
        t0 = time.perf_counter()
        minibatches = [next(batches) for _ in range(run.spec.local_minibatches)]
        sums = all_reduce_sum(train_step(run, minibatches), run.info) / run.spec.batch
        run.step += 1
        row = {
            "step": run.step,
            "epoch": epoch,
            "lr": run.schedule.rate(run.step - 1),
            "loss": float(sums[:3].sum()),
            "box": float(sums[0]),
            "obj": float(sums[1]),
            "cls": float(sums[2]),
            "darknet_loss": float(sums[3]),
            "net_w": minibatches[0][0].shape[3],
            "net_h": minibatches[0][0].shape[2],
            "images_per_s": run.spec.batch / (time.perf_counter() - t0),
        }
        run.history.append(row)
        if len(run.history) == ESTIMATE_AFTER and run.info.is_main:
            print(time_estimate(run), file=sys.stderr, flush=True)
        if not math.isfinite(row["loss"]):
            raise FloatingPointError(f"step {run.step}: the loss is not finite: {row}")
        if run.log is not None:
            run.log.step(row)
        if stop_after is not None and run.step >= stop_after:
            return  # an interruption: no checkpoint beyond the last periodic one
        at_end = run.step == run.max_steps
        if run.step % run.config.eval_every == 0 or (at_end and run.config.eval_at_end):
            evaluate_and_save(run)
        elif at_end or run.step % run.config.checkpoint_every == 0:
            save_state(run, "last")
        if run.interrupted:
            save_state(run, "last")
            raise Interrupted(f"interrupted at step {run.step}; resume with --resume")


def evaluate_and_save(run: Run) -> None:
    """Evaluate (main process), keep ``best`` by mAP@0.5, always write ``last``."""
    if run.info.is_main:
        result, dets = evaluate(
            run.eval_model,
            run.model.heads,
            run.valid_tds,
            run.info.device,
            run.config.conf_thresh,
            run.config.nms_iou,
            run.config.confusion_conf,
        )
        run.metrics = result.summary()
        if run.log is not None:
            run.log.evaluation(run.step, run.metrics)
        score = run.metrics["map50"]
        if math.isfinite(score) and score > run.best_map:
            run.best_map = score
            save_state(run, "best")
            write_eval_outputs(result, dets, run.valid_tds, run.out / "eval_best")
        write_eval_outputs(result, dets, run.valid_tds, run.out / "eval_last", plot=False)
    save_state(run, "last")


def checkpoint_state(run: Run) -> dict[str, Any]:
    """Plain tensors, numbers and strings only (``torch.load(weights_only=True)``)."""
    return {
        "model": run.model.state_dict(),
        "optimizer": run.optimizer.state_dict(),
        "scheduler": {"step": run.step, **to_mapping(asdict(run.schedule))},
        "ema": run.ema.state_dict() if run.ema is not None else {},
        "scaler": run.scaler.state_dict(),
        "config": to_mapping(run.config),
        "cfg_text": run.cfg.text,
        "data_hash": run.data_hash,
        "class_names": list(run.valid_tds.ds.class_names),
        "step": run.step,
        "best_map50": run.best_map,
        "metrics": dict(run.metrics),
    }


def save_state(run: Run, name: str) -> None:
    """``<name>.pt`` and ``<name>.weights`` (the evaluated weights, for darknet), main only."""
    if not run.info.is_main:
        return
    header = WeightsHeader(seen=run.step * run.spec.batch)
    weights = darknet_weights_bytes(run.eval_model, header=header)
    write_checkpoint_pair(
        run.out / f"{name}.pt",
        DETECTOR_TRAINING,
        checkpoint_state(run),
        run.out / f"{name}.weights",
        weights,
    )


def resume(run: Run, path: Path) -> None:
    """Continue exactly where ``path`` was written: weights, optimiser, EMA, step."""
    for target in (path, path.with_suffix(".weights")):
        remove_stale_partials(target)  # left by a run killed while saving
    if not path.exists():
        raise CheckpointError(f"{path}: nothing to resume (no last.pt in the run folder)")
    state = read_checkpoint_of(path, DETECTOR_TRAINING, run.info.device)
    if state["data_hash"] != run.data_hash:
        raise CheckpointError(f"{path}: written for other data (hash {state['data_hash']})")
    if state["cfg_text"] != run.cfg.text:
        raise CheckpointError(f"{path}: written for another cfg than {run.config.cfg}")
    run.model.load_state_dict(state["model"])
    run.optimizer.load_state_dict(state["optimizer"])
    run.scaler.load_state_dict(state["scaler"])
    if run.ema is not None and state["ema"]:
        run.ema.load_state_dict(state["ema"])
    run.step = int(state["step"])
    run.best_map = float(state["best_map50"])
    run.metrics = dict(state["metrics"])
    if run.info.is_main and not partner_intact(path, state):  # killed between the two renames
        header = WeightsHeader(seen=run.step * run.spec.batch)
        save_darknet_weights(run.eval_model, path.with_suffix(".weights"), header=header)


def finish(run: Run) -> RunResult:
    broadcast_buffers(run.model, run.info)
    barrier(run.info)
    if run.log is not None:
        run.log.close()
    best = run.out / "best.pt"
    return RunResult(
        run.out,
        run.step,
        run.out / "last.pt",
        best if best.exists() else None,
        run.out / "last.weights",
        dict(run.metrics),
        run.history,
        run.model,
    )


@contextlib.contextmanager
def _checkpoint_on_ctrl_c(run: Run) -> Iterator[None]:
    """The first Ctrl-C (SIGINT) lets the step finish, then the loop writes ``last`` and raises
    :class:`~strawpick.errors.Interrupted`; a second one stops at once (KeyboardInterrupt).
    One process only: under torchrun every rank would need to agree on the step."""
    if run.info.world > 1 or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT) or signal.default_int_handler

    def first_ctrl_c(signum: int, frame: object) -> None:
        run.interrupted = True
        signal.signal(signal.SIGINT, previous)

    signal.signal(signal.SIGINT, first_ctrl_c)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def train_detector(config: TrainConfig, *, stop_after: int | None = None) -> RunResult:
    """Train a detector as ``config`` says; ``stop_after`` ends the run after that step as an
    interruption would (no final checkpoint), for resume tests and time-sliced training."""
    run = setup(config)
    try:
        with _checkpoint_on_ctrl_c(run):
            while run.step < run.max_steps:
                train_one_epoch(run, stop_after)
                if stop_after is not None and run.step >= stop_after:
                    break
        return finish(run)
    finally:
        if run.log is not None:
            run.log.close()

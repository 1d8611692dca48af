"""The detector training and evaluation configs (frozen, validated, saved with every run).

Every ``None`` means "as the darknet cfg says": batch, subdivisions, learning rate, burn-in,
max_batches, network size, multi-scale (``random`` of the [yolo] layers).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from strawpick.config import ConfigError, check_range, spec
from strawpick.constants import (
    DETECTION_CONFIDENCE,
    EVAL_CONFIDENCE,
    NMS_IOU,
    OBSTACLE_CONFIDENCE,
    PRECISION_FLOOR,
    RECALL_TARGET,
)

Policy = Literal["cfg", "constant", "steps", "sgdr", "cosine"]


@dataclass(frozen=True)
class TrainConfig:
    """``strawpick train detector``: what to train, on what, for how long, and how."""

    cfg: Path
    data: Path
    out: Path = spec(Path("runs/detector"), help="run folder")
    weights: Path | None = spec(
        None,
        help="start: darknet .weights (partial ok), .pt, or a shipped model's file name "
        "(yolov4-tiny-strawberry.weights)",
    )
    cutoff: int | None = spec(None, lo=1, help="layers of --weights to load (None: all held)")
    freeze: bool = spec(False, help="freeze the layers loaded from --weights (transfer learning)")
    max_batches: int | None = spec(
        None, lo=1, help="optimiser steps (darknet iterations; None: the cfg's)"
    )
    epochs: int | None = spec(None, lo=1, help="passes over the training images instead")
    device: str = spec("cpu", help="cpu, cuda or cuda:N")
    resume: bool = spec(False, help="continue the run in --out exactly")
    seed: int = spec(0, help="data order, augmentation and initial weights")
    batch: int | None = spec(None, lo=1, help="images per optimiser step (all processes)")
    subdivisions: int | None = spec(None, lo=1, help="mini-batches per step (accumulation)")
    width: int | None = spec(None, lo=32, hi=4096, unit="px")
    height: int | None = spec(None, lo=32, hi=4096, unit="px")
    learning_rate: float | None = spec(None, lo=0.0, hi=1.0)
    burn_in: int | None = spec(None, lo=0)
    policy: Policy = "cfg"
    lr_min: float = spec(1e-5, lo=0.0, hi=1.0, help="sgdr / cosine floor")
    sgdr_cycle: int = spec(0, lo=0, help="first sgdr cycle in steps (0: max_batches)")
    sgdr_mult: int = spec(2, lo=1)
    multiscale: bool | None = None  # None: the cfg's random=1
    augment: bool = True
    mosaic: bool | None = None  # None: the cfg's mosaic
    ema: bool = True
    ema_decay: float = spec(0.9999, lo=0.0, hi=0.999999)
    amp: bool = True  # mixed precision, CUDA only
    #: bfloat16 autocast of the network on the CPU (weights, optimiser and the darknet loss stay
    #: fp32): about 2x the step rate on CPUs with AVX-512 BF16 (benchmarks/bench_train.py
    #: --variants); off by default, so a run's numbers stay those of fp32 unless asked
    cpu_bf16: bool = False
    channels_last: bool = False  # NHWC memory format for the network and its input
    bn_momentum: float | None = spec(None, lo=0.0, hi=1.0, help="None: darknet's 0.01")
    scale_cls: bool = False  # scale class deltas by cls_normalizer (darknet does not)
    workers: int = spec(2, lo=0, hi=64, help="data loader worker processes")
    eval_every: int = spec(1000, lo=1, help="steps between evaluations")
    eval_at_end: bool = True
    checkpoint_every: int = spec(100, lo=1, help="steps between last.pt checkpoints")
    class_map: tuple[str, ...] = ()  # SRC=NAME entries (strawpick.datasets.class_map)
    mix_data: Path | None = spec(
        None,
        help="a second dataset (e.g. strawpick data synth output) whose train images join "
        "training, so classes your data lacks (unripe) are not forgotten; validation stays "
        "on --data",
    )
    mix_images: int | None = spec(None, lo=1, help="mix_data images to add (None: all)")
    train_split: str = "train"
    valid_split: str = "valid"
    conf_thresh: float = spec(EVAL_CONFIDENCE, lo=0.0, hi=1.0, help="evaluation score threshold")
    nms_iou: float = spec(NMS_IOU, lo=0.0, hi=1.0)
    confusion_conf: float = spec(
        DETECTION_CONFIDENCE, lo=0.0, hi=1.0, help="the paper's runtime confidence"
    )
    tensorboard: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        check_range(self)
        if self.max_batches is not None and self.epochs is not None:
            raise ConfigError(
                f"TrainConfig: give max_batches ({self.max_batches}) or epochs "
                f"({self.epochs}), not both"
            )
        if self.freeze and self.weights is None:
            raise ConfigError("TrainConfig.freeze = True needs weights to freeze")
        if self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:"):
            raise ConfigError(f"TrainConfig.device = {self.device!r}: expected cpu or cuda[:N]")
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is not None and value % 32:
                raise ConfigError(f"TrainConfig.{name} = {value} must be a multiple of 32")


@dataclass(frozen=True)
class EvalConfig:
    """``strawpick eval detector``: a cfg, its weights, a dataset split, and the outputs."""

    cfg: Path
    weights: Path
    data: Path
    out: Path = spec(Path("runs/eval"), help="output folder")
    split: str = spec("valid", help="split to evaluate (all images without one)")
    device: str = spec("cpu", help="cpu, cuda or cuda:N")
    width: int | None = spec(
        None, lo=32, hi=4096, unit="px", help="network input width (None: the cfg's)"
    )
    height: int | None = spec(
        None, lo=32, hi=4096, unit="px", help="network input height (None: the cfg's)"
    )
    conf_thresh: float = spec(EVAL_CONFIDENCE, lo=0.0, hi=1.0, help="AP score threshold")
    nms_iou: float = spec(NMS_IOU, lo=0.0, hi=1.0)
    confusion_conf: float = spec(
        DETECTION_CONFIDENCE, lo=0.0, hi=1.0, help="the target's runtime threshold (and confusion)"
    )
    obstacle_conf: float = spec(
        OBSTACLE_CONFIDENCE, lo=0.0, hi=1.0, help="the obstacle classes' runtime threshold"
    )
    recall_target: float = spec(
        RECALL_TARGET, lo=0.0, hi=1.0, help="report each class's threshold reaching this recall"
    )
    precision_floor: float = spec(
        PRECISION_FLOOR, lo=0.0, hi=1.0, help="report each class's highest recall at this precision"
    )
    batch: int = spec(8, lo=1)

    def __post_init__(self) -> None:
        check_range(self)


def resolve_out(path: Path) -> Path:
    """The run folder, created."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    return path

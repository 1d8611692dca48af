"""What ``strawpick train embedding-head`` runs, without torch (the command line's options are
its fields; :mod:`strawpick.train.embedding.trainer` runs it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from strawpick.config import check_range, spec
from strawpick.models.embedding_head_config import EmbeddingHeadConfig


@dataclass(frozen=True)
class EmbeddingTrainConfig:
    """detector: the detector's ONNX file (the head is tied to it); cfg / weights: the darknet
    files (or ``weights`` a training checkpoint) it was exported from, used once to find the
    source tensor. classes: MOT class numbers whose boxes train the head (1: ripe)."""

    detector: Path
    weights: Path
    sequences: Path
    val_sequences: Path
    cfg: str | None = None
    out: Path = spec(Path("runs/embedding_head"), help="run folder")
    head: EmbeddingHeadConfig = field(default_factory=EmbeddingHeadConfig)
    classes: tuple[int, ...] = spec((1,), lo=0)
    min_visibility: float = spec(0.5, lo=0.0, hi=1.0)
    min_size: float = spec(12.0, unit="px", lo=1.0, help="smaller boxes (height) are skipped")
    jitter: float = spec(0.05, lo=0.0, hi=1.0, help="box corner noise x box height")
    jitters: int = spec(3, lo=0, hi=32, help="jittered copies per labelled box")
    epochs: int = spec(40, lo=1, hi=10_000, help="epochs")
    batch_size: int = spec(512, lo=8, hi=65_536)
    lr: float = spec(1e-3, lo=1e-6, hi=1.0)
    weight_decay: float = spec(1e-4, lo=0.0, hi=1.0)
    kappa_init: float = spec(10.0, lo=0.01, hi=100.0)
    gallery_frames: int = spec(15, unit="frames", lo=1)
    query_from: int = spec(31, unit="frames", lo=1)
    model_version: str = spec("0", help="the head's model_version metadata")
    seed: int = spec(0, help="box jitter, batches and initial weights")
    progress: bool = spec(True, help="progress bar")

    def __post_init__(self) -> None:
        check_range(self)

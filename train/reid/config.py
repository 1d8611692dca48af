"""What ``strawpick train reid`` runs, without torch (the command line's options are its
fields; :mod:`strawpick.train.reid.trainer` runs it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from strawpick.config import check_range, spec
from strawpick.models.descriptor_config import DescriptorConfig


@dataclass(frozen=True)
class ReidTrainConfig:
    """What ``strawpick train reid`` runs; saved as ``config.yaml`` beside the outputs."""

    data: Path
    out: Path = spec(Path("runs/reid"), help="run folder")
    epochs: int = spec(30, lo=1, hi=100_000, help="epochs")
    identities_per_batch: int = spec(32, lo=1, hi=4096, help="P: identities per batch")
    crops_per_identity: int = spec(4, lo=1, hi=1024, help="K: crops per identity")
    steps_per_epoch: int = spec(0, lo=0, help="0: crops / (P K), at least 1")
    lr: float = spec(1e-3, lo=0.0, hi=1.0, help="Adam learning rate")
    kappa_init: float = spec(
        0.6931471805599453, lo=1e-3, hi=100.0, help="cosine softmax scale at the start (log 2)"
    )
    flip: bool = True
    jitter: float = spec(0.2, lo=0.0, hi=1.0, help="brightness/contrast/saturation range")
    validation_fraction: float = spec(0.15, lo=0.0, hi=0.9, help="for a flat identity set")
    max_queries: int = spec(5, lo=1, help="validation queries per identity")
    descriptor: DescriptorConfig = field(default_factory=DescriptorConfig)
    seed: int = spec(0, help="batches, augmentation and initial weights")
    device: str = spec("cpu", help="cpu, cuda or cuda:N")
    workers: int = spec(0, lo=0, hi=64, help="data loader workers")
    resume: bool = spec(False, help="continue from OUT/last.pt")
    tensorboard: bool = True
    progress: bool = spec(True, help="progress bar")

    def __post_init__(self) -> None:
        check_range(self)
        if not (self.device == "cpu" or self.device.startswith(("cuda", "mps"))):
            raise ValueError(
                f"ReidTrainConfig.device: expected cpu, cuda or cuda:N, got {self.device!r}"
            )

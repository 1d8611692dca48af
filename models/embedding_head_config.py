"""The embedding head's options, without torch (configs and command lines read them;
:mod:`strawpick.models.embedding_head` builds the head)."""

from __future__ import annotations

from dataclasses import dataclass

from strawpick.config import check_range, spec


@dataclass(frozen=True)
class EmbeddingHeadConfig:
    """layer: the cfg layer whose output is pooled (16: yolov4-tiny's stride-8 backbone output,
    the best of the layers compared in docs/tracking.md); pool: RoI cells per side; sampling:
    bilinear samples per cell and axis.

    The defaults, one cell with one sample (the feature vector at the box's centre), are the
    cheapest: the pooling reads the detector's map right after the detector has run, from
    memory rather than cache, and each sample per box touches every channel plane; at 30 berries
    on the robot's 2 cores 2 x 2 cells with 2 x 2 samples took 1.1 ms, 2 x 2 with one sample
    1.0 ms, one cell 0.4-0.6 ms. ``pool=2`` re-identifies better (docs/tracking.md, "An
    embedding head") for about 0.5 ms more."""

    layer: int = spec(16, lo=0, hi=1000, help="cfg layer pooled")
    pool: int = spec(1, lo=1, hi=8, help="RoI cells per side")
    sampling: int = spec(1, lo=1, hi=8, help="bilinear samples per cell and axis")
    feature_dim: int = spec(128, lo=8, hi=4096)

    def __post_init__(self) -> None:
        check_range(self)

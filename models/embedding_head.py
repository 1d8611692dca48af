"""The embedding head: Deep SORT appearance features pooled from a frozen detector's feature map.

For each box (network-input pixels) of one image, ``pool`` x ``pool`` cells of the source
feature map (C channels, ``stride`` input pixels per cell) are averaged with RoIAlign
(half-pixel centres, ``sampling`` x ``sampling`` bilinear samples per cell; ONNX ``RoiAlign``
computes the same), flattened to ``C pool^2`` values, projected linearly to ``feature_dim``
and L2 normalised. The runtime side, and why, is :mod:`strawpick.runtime.embedding`.

The projection's bias absorbs the mean of the detector's features (leaky-ReLU outputs, mostly
positive): without it every berry's raw pooled vector points much the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import roi_align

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

    layer: int = spec(16, lo=0, hi=1000)
    pool: int = spec(1, lo=1, hi=8)
    sampling: int = spec(1, lo=1, hi=8)
    feature_dim: int = spec(128, lo=8, hi=4096)

    def __post_init__(self) -> None:
        check_range(self)


class EmbeddingHead(nn.Module):
    """(1, C, H, W) feature map and (N, 4) xyxy boxes in input pixels -> (N, D) unit features."""

    def __init__(self, channels: int, stride: int, config: EmbeddingHeadConfig | None = None):
        super().__init__()
        self.config = config or EmbeddingHeadConfig()
        if channels <= 0 or stride <= 0:
            raise ValueError(f"EmbeddingHead: channels {channels} and stride {stride} must be > 0")
        self.channels, self.stride = channels, stride
        p = self.config.pool
        self.fc = nn.Linear(channels * p * p, self.config.feature_dim)

    def pooled(self, feature_map: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """(1, C, H, W), (N, 4) -> (N, C pool^2) RoI-averaged cells."""
        rois = torch.cat([torch.zeros_like(boxes[:, :1]), boxes], dim=1)
        p = self.config.pool
        sampling = self.config.sampling
        cells = roi_align(feature_map, rois, (p, p), 1.0 / self.stride, sampling, True)
        return cells.flatten(1)

    def project(self, pooled: torch.Tensor) -> torch.Tensor:
        """(N, C pool^2) -> (N, D) unit features."""
        return F.normalize(self.fc(pooled), dim=1, eps=1e-8)

    def forward(self, feature_map: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        return self.project(self.pooled(feature_map, boxes))

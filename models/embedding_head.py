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

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import roi_align

from strawpick.models.embedding_head_config import EmbeddingHeadConfig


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

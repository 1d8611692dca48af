"""The Deep SORT appearance descriptor: the cosine metric learning network (Wojke and Bewley,
2018), and its cosine softmax classifier.

Layers (input 128x64 RGB, H x W; ``/2`` halves the resolution):

    conv 3x3, 32, BN, ELU            128 x 64
    conv 3x3, 32, BN, ELU            128 x 64
    max pool 3x3 /2                   64 x 32
    residual 32, 32 (first)           64 x 32
    residual 32                       64 x 32
    residual 64 /2                    32 x 16
    residual 64                       32 x 16
    residual 128 /2                   16 x 8
    residual 128                      16 x 8
    flatten, dropout, dense 128, BN, ELU
    L2 normalisation                  128

Residual blocks are pre-activation (BN, ELU, then conv 3x3 BN ELU, dropout, conv 3x3), with a
1x1 stride-2 projection on the shortcut where the width doubles; the first block takes the
stem's activations as they are. Batch normalisation is TF-slim's default, a learned shift and no
scale, and a convolution followed by it has no bias: that is how the original counts 2,800,864
trainable parameters at 128x64 (without the classifier), which :func:`count_parameters` checks.

The input is (B, 3, H, W) float in [0, 1] (see ``strawpick.runtime.tracking.crops``); the
output (B, 128) unit-norm features, compared by cosine distance in the tracker.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from strawpick.models.descriptor_config import DescriptorConfig


class ShiftBatchNorm(nn.Module):
    """Batch normalisation with a learned shift and no scale (TF-slim's default), over the
    channel axis 1 of (B, C) or (B, C, H, W). eps is slim's 1e-3; the running statistics use
    PyTorch's momentum 0.1 (slim's decay 0.999 suits its 100k-step runs, not short ones)."""

    def __init__(self, channels: int, momentum: float = 0.1, eps: float = 1e-3) -> None:
        super().__init__()
        self.bias = nn.Parameter(torch.zeros(channels))
        self.running_mean: torch.Tensor
        self.running_var: torch.Tensor
        self.register_buffer("running_mean", torch.zeros(channels))
        self.register_buffer("running_var", torch.ones(channels))
        self.momentum, self.eps = momentum, eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.batch_norm(
            x,
            self.running_mean,
            self.running_var,
            training=self.training,
            momentum=self.momentum,
            eps=self.eps,
        )
        return x + self.bias.view((1, -1) + (1,) * (x.dim() - 2))


def _activation(name: str) -> nn.Module:
    return nn.ELU(inplace=True) if name == "elu" else nn.ReLU(inplace=True)


class ConvBNAct(nn.Sequential):
    """conv 3x3 (no bias), shift-only BN, activation (ELU in the original)."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, activation: str = "elu") -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, 3, stride, padding=1, bias=False),
            ShiftBatchNorm(c_out),
            _activation(activation),
        )


class ResidualBlock(nn.Module):
    """Pre-activation residual block; ``c_out == 2 * c_in`` halves the resolution."""

    def __init__(
        self,
        c_in: int,
        c_out: int,
        dropout: float,
        is_first: bool = False,
        activation: str = "elu",
    ) -> None:
        super().__init__()
        if c_out not in (c_in, 2 * c_in):
            raise ValueError(f"ResidualBlock: c_out {c_out} must be c_in {c_in} or twice it")
        stride = 2 if c_out != c_in else 1
        self.pre = (
            nn.Identity()
            if is_first
            else nn.Sequential(ShiftBatchNorm(c_in), _activation(activation))
        )
        self.inner = nn.Sequential(
            ConvBNAct(c_in, c_out, stride, activation),
            nn.Dropout(dropout),
            nn.Conv2d(c_out, c_out, 3, 1, padding=1, bias=True),
        )
        self.projection = (
            nn.Conv2d(c_in, c_out, 1, 2, bias=False) if c_out != c_in else nn.Identity()
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.projection(x) + self.inner(self.pre(x))


def _out_size(n: int) -> int:
    """A 3x3 / 2 layer with padding 1 maps n to ceil(n / 2)."""
    return (n + 1) // 2


class Descriptor(nn.Module):
    """(B, 3, H, W) float in [0, 1] -> (B, feature_dim) unit-norm appearance features."""

    def __init__(self, config: DescriptorConfig | None = None) -> None:
        super().__init__()
        self.config = config or DescriptorConfig()
        h, w = self.config.input_hw
        d, c, a = self.config.dropout, self.config.width, self.config.activation
        self.stem = nn.Sequential(ConvBNAct(3, c, 1, a), ConvBNAct(c, c, 1, a))
        self.pool = nn.MaxPool2d(3, 2, padding=1)
        self.blocks = nn.Sequential(
            ResidualBlock(c, c, d, is_first=True, activation=a),
            ResidualBlock(c, c, d, activation=a),
            ResidualBlock(c, 2 * c, d, activation=a),
            ResidualBlock(2 * c, 2 * c, d, activation=a),
            ResidualBlock(2 * c, 4 * c, d, activation=a),
            ResidualBlock(4 * c, 4 * c, d, activation=a),
        )
        for _ in range(3):  # pool and two strided blocks
            h, w = _out_size(h), _out_size(w)
        self.dropout = nn.Dropout(d)
        self.fc = nn.Linear(4 * c * h * w, self.config.feature_dim, bias=False)
        self.fc_norm = ShiftBatchNorm(self.config.feature_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.blocks(self.pool(self.stem(x)))  # (B, 4 width, H/8, W/8)
        x = self.dropout(torch.flatten(x, 1))
        # ELU here with either activation: one cheap pass over (B, D), and no feature vector
        # is ever all zeros (which ReLU would allow) before the normalisation
        x = F.elu(self.fc_norm(self.fc(x)))  # (B, feature_dim)
        return F.normalize(x, dim=1, eps=1e-8)


class CosineSoftmax(nn.Module):
    """The cosine softmax classifier: logits = kappa * <f, w_c / |w_c|>, kappa = softplus(s).

    s is learned; :meth:`penalty` is its small L2 penalty (the original's 0.1 weight, TF's
    l2_loss halving). The original starts at s = 0 (kappa = log 2 ~ 0.69), from where Adam at
    1e-3 raises kappa by about 1 per 1,000 steps: right for its 100k-step runs, while a run of a
    few thousand steps spends them near a uniform softmax; ``kappa_init`` starts higher. Used in
    training only; the tracker needs the features.
    """

    def __init__(
        self,
        feature_dim: int,
        num_classes: int,
        scale_l2: float = 0.1,
        kappa_init: float = math.log(2.0),
    ) -> None:
        super().__init__()
        if kappa_init <= 0:
            raise ValueError(f"CosineSoftmax: kappa_init must be > 0, got {kappa_init}")
        self.weight = nn.Parameter(torch.randn(num_classes, feature_dim) * 1e-3)
        # softplus^-1(k) = log(exp(k) - 1), written stably for large k
        s0 = kappa_init + math.log(-math.expm1(-kappa_init))
        self.scale = nn.Parameter(torch.tensor(s0, dtype=torch.float32))
        self.scale_l2 = scale_l2

    @property
    def kappa(self) -> torch.Tensor:
        return F.softplus(self.scale)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, D) unit features -> (B, num_classes) logits."""
        return self.kappa * features @ F.normalize(self.weight, dim=1).T

    def penalty(self) -> torch.Tensor:
        return 0.5 * self.scale_l2 * self.scale**2


def count_parameters(module: nn.Module) -> int:
    """Trainable parameters of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)

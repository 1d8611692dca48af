"""The torch modules of darknet's layer types, with darknet's exact semantics.

Each module's ``forward`` takes the previous layer's output and the list of all earlier
outputs (for route and shortcut); shapes are (B, C, H, W) float32.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from strawpick.models.cfg import ConvolutionalBlock, MaxpoolBlock, RouteBlock, ShortcutBlock

BN_EPS = 1e-5  # darknet's normalize_cpu: (x - mean) / sqrt(variance + .00001)
MISH_THRESHOLD = 20.0  # darknet's softplus threshold inside mish
LEAKY_SLOPE = 0.1


def mish(x: torch.Tensor) -> torch.Tensor:
    """darknet's mish: x * tanh(softplus(x)), softplus(x) = x above 20, exp(x) below -20.

    torch's fused ``F.mish`` computes log1p(exp(x)) everywhere; above 20 that equals x and
    below -20 it equals exp(x) to float32 precision (the relative difference is exp(x) / 2 <
    1e-9), so it is darknet's function in float32, and several times faster than spelling
    the two thresholds out.
    """
    return F.mish(x)


def activate(x: torch.Tensor, name: str) -> torch.Tensor:
    """Apply a darknet activation by its cfg name (the names cfg.ACTIVATIONS lists)."""
    if name == "linear":
        return x
    if name == "leaky":
        return F.leaky_relu(x, LEAKY_SLOPE)
    if name == "mish":
        return mish(x)
    if name == "logistic":
        return torch.sigmoid(x)
    raise ValueError(f"activation {name!r} is not implemented")


class Layer(nn.Module):
    """Base class: ``forward(x, outputs)``, x the previous layer's output."""

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        raise NotImplementedError


class Convolutional(Layer):
    """Convolution, then batch norm (no conv bias) or a conv bias, then the activation."""

    def __init__(self, block: ConvolutionalBlock, in_channels: int) -> None:
        super().__init__()
        self.activation = block.activation
        bn = bool(block.batch_normalize)
        self.conv = nn.Conv2d(
            in_channels,
            block.filters,
            block.size,
            stride=block.stride,
            padding=block.padding_px,
            groups=block.groups,
            bias=not bn,
        )
        self.bn = nn.BatchNorm2d(block.filters, eps=BN_EPS, momentum=0.01) if bn else None

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        x = self.conv(x)
        if self.bn is not None:
            x = self.bn(x)
        return activate(x, self.activation)


class Maxpool(Layer):
    """darknet's maxpool: total padding ``size - 1`` by default, ``padding // 2`` on the
    left/top and the rest on the right/bottom, padded cells never win (-inf)."""

    def __init__(self, block: MaxpoolBlock) -> None:
        super().__init__()
        self.size, self.stride = block.size, block.stride
        first = block.padding // 2
        self.pad = (first, block.padding - first, first, block.padding - first)

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        if any(self.pad):
            x = F.pad(x, self.pad, mode="constant", value=float("-inf"))
        return F.max_pool2d(x, self.size, self.stride)


class Route(Layer):
    """Concatenate earlier outputs along channels; with ``groups`` each input is split into
    ``groups`` channel chunks separately and chunk ``group_id`` of each is taken."""

    def __init__(self, block: RouteBlock) -> None:
        super().__init__()
        self.layers, self.groups, self.group_id = block.layers, block.groups, block.group_id

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        parts = []
        for i in self.layers:
            y = outputs[i]
            assert y is not None, f"route input {i} was not kept"
            if self.groups > 1:
                step = y.shape[1] // self.groups
                y = y[:, self.group_id * step : (self.group_id + 1) * step]
            parts.append(y)
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)


class Shortcut(Layer):
    """Add earlier outputs to the previous layer's output, then the activation."""

    def __init__(self, block: ShortcutBlock) -> None:
        super().__init__()
        self.from_, self.activation = block.from_, block.activation

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        for i in self.from_:
            y = outputs[i]
            assert y is not None, f"shortcut input {i} was not kept"
            x = x + y
        return activate(x, self.activation)


class Upsample(Layer):
    """Nearest-neighbour upsampling by an integer stride."""

    def __init__(self, stride: int) -> None:
        super().__init__()
        self.stride = stride

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        return F.interpolate(x, scale_factor=float(self.stride), mode="nearest")


class YoloPassThrough(Layer):
    """The [yolo] layer inside the network: it passes its input on; its activation and the
    decode live in :mod:`strawpick.models.yolo` so that training sees the raw output."""

    def forward(self, x: torch.Tensor, outputs: list[torch.Tensor | None]) -> torch.Tensor:
        return x

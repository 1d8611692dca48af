"""The darknet network as a torch module, built from a parsed cfg through an explicit table.

``Darknet(cfg)(x)`` takes (B, 3, H, W) float32 RGB / 255 (H, W multiples of the largest
stride; any aspect ratio) and returns, for each [yolo] layer in cfg order, the raw output of
the layer feeding it reshaped to (B, A, 5 + C, H_k, W_k), A = len(mask), second axis x, y, w,
h, objectness, class scores. :meth:`Darknet.forward_layers` returns every layer's output.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from strawpick.models.cfg import (
    Block,
    ConvolutionalBlock,
    DarknetCfg,
    MaxpoolBlock,
    RouteBlock,
    ShortcutBlock,
    UpsampleBlock,
    YoloBlock,
    load_cfg,
    parse_cfg,
)
from strawpick.models.layers import (
    Convolutional,
    Layer,
    Maxpool,
    Route,
    Shortcut,
    Upsample,
    YoloPassThrough,
)
from strawpick.models.summary import LayerInfo, layer_table
from strawpick.models.yolo import YoloHead, yolo_activation


def build_conv(block: Block, info: LayerInfo) -> Layer:
    assert isinstance(block, ConvolutionalBlock)
    return Convolutional(block, info.input[0])


def build_maxpool(block: Block, info: LayerInfo) -> Layer:
    assert isinstance(block, MaxpoolBlock)
    return Maxpool(block)


def build_route(block: Block, info: LayerInfo) -> Layer:
    assert isinstance(block, RouteBlock)
    return Route(block)


def build_shortcut(block: Block, info: LayerInfo) -> Layer:
    assert isinstance(block, ShortcutBlock)
    return Shortcut(block)


def build_upsample(block: Block, info: LayerInfo) -> Layer:
    assert isinstance(block, UpsampleBlock)
    return Upsample(block.stride)


def build_yolo(block: Block, info: LayerInfo) -> Layer:
    assert isinstance(block, YoloBlock)
    return YoloPassThrough()


BUILDERS: dict[type, Callable[[Block, LayerInfo], Layer]] = {
    ConvolutionalBlock: build_conv,
    MaxpoolBlock: build_maxpool,
    RouteBlock: build_route,
    ShortcutBlock: build_shortcut,
    UpsampleBlock: build_upsample,
    YoloBlock: build_yolo,
}


class Darknet(nn.Module):
    """A darknet cfg as a torch module (see the module docstring for the I/O contract).

    Attributes: ``cfg`` the parsed cfg, ``cfg_text`` its source text, ``net`` its typed [net]
    options, ``heads`` one :class:`YoloHead` per [yolo] layer, ``table`` the layer table at
    the cfg's size, ``layers`` the modules (``layers.<i>`` in the state_dict).
    """

    def __init__(self, cfg: DarknetCfg) -> None:
        super().__init__()
        self.cfg = cfg
        self.cfg_text = cfg.text
        self.net = cfg.net
        self.table = layer_table(cfg)
        self.layers = nn.ModuleList(
            BUILDERS[type(b)](b, r) for b, r in zip(cfg.layers, self.table, strict=True)
        )
        self.heads: list[YoloHead] = []
        for block, row in zip(cfg.layers, self.table, strict=True):
            if isinstance(block, YoloBlock):
                _, gh, gw = row.output
                stride = cfg.net.width // gw
                self.heads.append(YoloHead.from_block(block, stride, (gh, gw)))
        self._keep = self._referenced_layers()

    @staticmethod
    def from_file(path: str) -> Darknet:
        return Darknet(load_cfg(path))

    @staticmethod
    def from_text(text: str, source: str = "<cfg>") -> Darknet:
        return Darknet(parse_cfg(text, source))

    def _referenced_layers(self) -> frozenset[int]:
        keep: set[int] = set()
        for block in self.cfg.layers:
            if isinstance(block, RouteBlock):
                keep.update(block.layers)
            elif isinstance(block, ShortcutBlock):
                keep.update(block.from_)
            elif isinstance(block, YoloBlock):
                keep.add(block.index - 1)
        return frozenset(keep)

    def _run(self, x: torch.Tensor, keep_all: bool) -> list[torch.Tensor | None]:
        if x.dim() != 4 or x.shape[1] != self.net.channels:
            raise ValueError(f"expected input (B, {self.net.channels}, H, W), got {tuple(x.shape)}")
        outputs: list[torch.Tensor | None] = []
        for i, layer in enumerate(self.layers):
            x = layer(x, outputs)
            outputs.append(x if keep_all or i in self._keep else None)
        return outputs

    def _head_view(self, y: torch.Tensor, head: YoloHead) -> torch.Tensor:
        b, _, h, w = y.shape
        return y.view(b, len(head.mask), 5 + head.classes, h, w)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) -> one raw (B, A, 5 + C, H_k, W_k) tensor per [yolo] layer."""
        outputs = self._run(x, keep_all=False)
        raws = []
        for head in self.heads:
            y = outputs[head.index - 1]
            assert y is not None
            raws.append(self._head_view(y, head))
        return raws

    def forward_layers(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Every layer's output in darknet's terms: (B, C, H, W) for ordinary layers and the
        [yolo] activation, (B, A, 5 + C, H, W), for [yolo] layers."""
        outputs = self._run(x, keep_all=True)
        result: list[torch.Tensor] = []
        heads = {h.index: h for h in self.heads}
        for i, y in enumerate(outputs):
            assert y is not None
            result.append(
                yolo_activation(self._head_view(y, heads[i]), heads[i]) if i in heads else y
            )
        return result

    def conv_layers(self, cutoff: int | None = None) -> list[tuple[int, Convolutional]]:
        """(layer index, module) of every convolution among the first ``cutoff`` layers."""
        n = len(self.layers) if cutoff is None else cutoff
        return [(i, m) for i, m in enumerate(self.layers) if i < n and isinstance(m, Convolutional)]

"""darknet's layer table of a cfg: shapes, parameters, stored floats and BFLOPs per layer.

A pure walk over the parsed cfg (no torch), so that ``strawpick model info`` is cheap and the
torch builders and the ``.weights`` reader share one set of shapes. Counting follows darknet:
a convolution holds ``(c / groups) * filters * size * size`` weights and ``filters`` biases,
plus, with batch norm, ``filters`` scales (trainable) and a rolling mean and variance (stored in
``.weights`` but not trainable). BFLOPs are darknet's: ``2 * weights * out_h * out_w`` for a
convolution, ``size * size * c * out_h * out_w`` for a maxpool, ``out_w * out_h * out_c * n``
for a shortcut with ``n`` inputs, each divided by 1e9.
"""

from __future__ import annotations

from dataclasses import dataclass

from strawpick.models.cfg import (
    Block,
    CfgError,
    ConvolutionalBlock,
    DarknetCfg,
    MaxpoolBlock,
    RouteBlock,
    ShortcutBlock,
    UpsampleBlock,
    YoloBlock,
)

_KIND_NAMES: dict[type, str] = {
    ConvolutionalBlock: "conv",
    MaxpoolBlock: "max",
    RouteBlock: "route",
    ShortcutBlock: "shortcut",
    UpsampleBlock: "upsample",
    YoloBlock: "yolo",
}
Shape = tuple[int, int, int]  # (channels, height, width)
HEADER_BYTES = 20  # int32 major, minor, revision + uint64 seen (version 0.2.5)


@dataclass(frozen=True)
class LayerInfo:
    """One row of the layer table."""

    index: int
    kind: str
    block: Block
    input: Shape
    output: Shape
    params: int  # trainable: weights + biases + BN scales
    floats: int  # stored in .weights: params + BN rolling mean and variance
    bflops: float

    def describe(self) -> str:
        """The darknet-like row: index, type, filters, size/stride, input -> output, BFLOPs."""
        b = self.block
        detail = ""
        if isinstance(b, ConvolutionalBlock):
            groups = f" g{b.groups}" if b.groups > 1 else ""
            detail = f"{b.filters:6d}{groups:>4} {b.size:2d} x{b.size:2d}/{b.stride:2d}"
        elif isinstance(b, MaxpoolBlock):
            detail = f"{'':10} {b.size:2d} x{b.size:2d}/{b.stride:2d}"
        elif isinstance(b, RouteBlock):
            group = f" {b.group_id}/{b.groups}" if b.groups > 1 else ""
            detail = " ".join(str(i) for i in b.layers) + group
        elif isinstance(b, ShortcutBlock):
            detail = "from " + " ".join(str(i) for i in b.from_)
        elif isinstance(b, UpsampleBlock):
            detail = f"{'':13}{b.stride:2d}x"
        row = f"{self.index:4d} {self.kind[:8]:<8} {detail:<22}"
        c, h, w = self.input
        oc, oh, ow = self.output
        source = "" if isinstance(b, RouteBlock) else f"{w:4d} x{h:4d} x{c:4d}"
        row += f"{source:>17} -> {ow:4d} x{oh:4d} x{oc:4d}"
        return row + (f" {self.bflops:7.3f} BF" if self.bflops else "")


def _conv(b: ConvolutionalBlock, shape: Shape) -> tuple[Shape, int, int, float]:
    c, h, w = shape
    if c % b.groups:
        raise CfgError(f"line {b.line}: input channels {c} not divisible by groups={b.groups}")
    p = b.padding_px
    oh, ow = (h + 2 * p - b.size) // b.stride + 1, (w + 2 * p - b.size) // b.stride + 1
    if oh < 1 or ow < 1:
        raise CfgError(f"line {b.line}: convolution on {w}x{h} gives an empty output")
    nweights = (c // b.groups) * b.filters * b.size * b.size
    params = nweights + b.filters * (2 if b.batch_normalize else 1)
    floats = nweights + b.filters * (4 if b.batch_normalize else 1)
    return (b.filters, oh, ow), params, floats, 2.0 * nweights * oh * ow / 1e9


def _maxpool(b: MaxpoolBlock, shape: Shape) -> Shape:
    c, h, w = shape
    oh, ow = (h + b.padding - b.size) // b.stride + 1, (w + b.padding - b.size) // b.stride + 1
    if oh < 1 or ow < 1:
        raise CfgError(f"line {b.line}: maxpool on {w}x{h} gives an empty output")
    return c, oh, ow


def _route(b: RouteBlock, outputs: list[Shape]) -> Shape:
    first = outputs[b.layers[0]]
    channels = 0
    for i in b.layers:
        c, h, w = outputs[i]
        if (h, w) != first[1:]:
            raise CfgError(
                f"line {b.line}: route inputs differ in size: layer {b.layers[0]} is "
                f"{first[2]}x{first[1]}, layer {i} is {w}x{h}"
            )
        if c % b.groups:
            raise CfgError(f"line {b.line}: layer {i} has {c} channels, not divisible by groups")
        channels += c // b.groups
    return channels, first[1], first[2]


def _shortcut(b: ShortcutBlock, shape: Shape, outputs: list[Shape]) -> Shape:
    for i in b.from_:
        if outputs[i] != shape:
            raise CfgError(
                f"line {b.line}: shortcut adds layer {i} of shape {outputs[i]} (c, h, w) to the "
                f"previous layer's {shape}; darknet's resampling shortcut is not implemented"
            )
    return shape


def _yolo(b: YoloBlock, shape: Shape) -> Shape:
    expected = len(b.mask) * (5 + b.classes)
    if shape[0] != expected:
        raise CfgError(
            f"line {b.line}: [yolo] with {len(b.mask)} anchors in mask and {b.classes} classes "
            f"needs filters={expected} in the layer before it, got {shape[0]}"
        )
    return shape


def layer_table(
    cfg: DarknetCfg, width: int | None = None, height: int | None = None
) -> list[LayerInfo]:
    """Every layer's shapes and counts at ``width`` x ``height`` (default: the cfg's size).

    Raises CfgError (naming the cfg and the line) where the layers do not fit together.
    """
    shape: Shape = (cfg.net.channels, height or cfg.net.height, width or cfg.net.width)
    outputs: list[Shape] = []
    rows: list[LayerInfo] = []
    for b in cfg.layers:
        params = floats = 0
        bflops = 0.0
        try:
            if isinstance(b, ConvolutionalBlock):
                out, params, floats, bflops = _conv(b, shape)
            elif isinstance(b, MaxpoolBlock):
                out = _maxpool(b, shape)
                bflops = b.size * b.size * out[0] * out[1] * out[2] / 1e9
            elif isinstance(b, RouteBlock):
                out = _route(b, outputs)
            elif isinstance(b, ShortcutBlock):
                out = _shortcut(b, shape, outputs)
                bflops = out[0] * out[1] * out[2] * len(b.from_) / 1e9
            elif isinstance(b, UpsampleBlock):
                out = (shape[0], shape[1] * b.stride, shape[2] * b.stride)
            else:
                out = _yolo(b, shape)
        except CfgError as exc:
            raise CfgError(f"{cfg.source}: layer {b.index}: {exc}") from None
        kind = _KIND_NAMES[type(b)]
        rows.append(LayerInfo(b.index, kind, b, shape, out, params, floats, bflops))
        outputs.append(out)
        shape = out
    return rows


@dataclass(frozen=True)
class Totals:
    params: int
    floats: int
    weights_bytes: int
    bflops: float
    conv_layers: int


def totals(rows: list[LayerInfo], cutoff: int | None = None) -> Totals:
    """Sums over the first ``cutoff`` layers (all by default); bytes include the header."""
    rows = rows if cutoff is None else rows[:cutoff]
    floats = sum(r.floats for r in rows)
    return Totals(
        params=sum(r.params for r in rows),
        floats=floats,
        weights_bytes=HEADER_BYTES + 4 * floats,
        bflops=sum(r.bflops for r in rows),
        conv_layers=sum(isinstance(r.block, ConvolutionalBlock) for r in rows),
    )

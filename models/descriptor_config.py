"""The appearance descriptor's architecture options, without torch (configs and command lines
read them; :mod:`strawpick.models.descriptor` builds the network)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from strawpick.config import check_range, spec


@dataclass(frozen=True)
class DescriptorConfig:
    """input_hw: (height, width) pixels of a crop (the paper resized its berry crops to 128x256,
    read as 256 high and 128 wide). width: channels of the stem and first stage; the later
    stages have 2x and 4x (the original's 32). activation: the original's ELU, or ReLU, which
    ONNX Runtime's CPU provider fuses into the convolutions (ELU it runs as separate passes,
    with layout reorders around each: 30 berry crops took 2.5 ms with ReLU against 4.3 ms with
    ELU at 32x32, width 8). dropout: drop probability (the original keeps 0.6).

    The cost per crop scales with height x width x width**2: the original (128x64, width 32) is
    about 330 M multiply-adds; the berry-sized ``input_hw=(32, 32), width=8`` about 1/130 of it,
    for the loop's budget at 30 berries (docs/tracking.md, "A descriptor for the robot").
    """

    input_hw: tuple[int, int] = spec((128, 64), unit="px", lo=16, hi=1024)
    width: int = spec(32, lo=4, hi=256)
    activation: Literal["elu", "relu"] = "elu"
    feature_dim: int = spec(128, lo=8, hi=4096)
    dropout: float = spec(0.4, lo=0.0, hi=0.95)

    def __post_init__(self) -> None:
        check_range(self)

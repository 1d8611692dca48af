"""How a network is exported, without torch (the export commands' options are these fields;
:mod:`strawpick.export.onnx_export` exports)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from strawpick import CLASS_NAMES
from strawpick.config import check_range, spec

#: the ONNX opset of every export
DEFAULT_OPSET = 18


@dataclass(frozen=True)
class DetectorExportConfig:
    """How to export a detector. input size None = the cfg's [net] width / height; resize None =
    the geometry the cfg trains with (darknet's ``letter_box=1`` letterboxes, 0 resizes)."""

    input_width: int | None = None
    input_height: int | None = None
    output: Literal["raw", "decoded"] = spec("raw", help="raw [yolo] heads or decoded boxes")
    dynamic_batch: bool = spec(False, help="a batch axis of any size")
    batch_size: int = spec(1, lo=1, hi=1024, help="the static batch (dynamic_batch False)")
    opset: int = spec(DEFAULT_OPSET, lo=17, hi=23, help="ONNX opset")
    resize: Literal["letterbox", "resize"] | None = spec(
        None, help="input geometry (None: as the cfg trains, [net] letter_box)"
    )
    class_names: tuple[str, ...] = CLASS_NAMES
    model_version: str = spec("0", help="the model_version metadata")
    train_config_hash: str = ""

    def __post_init__(self) -> None:
        check_range(self)


@dataclass(frozen=True)
class DescriptorExportConfig:
    """How to export the appearance descriptor (input size and normalisation are the net's)."""

    dynamic_batch: bool = True
    batch_size: int = spec(1, lo=1, hi=1024)
    opset: int = spec(DEFAULT_OPSET, lo=17, hi=23)
    model_version: str = "0"
    train_config_hash: str = ""

    def __post_init__(self) -> None:
        check_range(self)

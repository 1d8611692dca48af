"""The models the project trained itself and ships (``models/zoo/``, see its MODEL_CARD.md).

The ONNX files are package data of ``strawpick.models`` but are read here as plain files, so the
robot runtime never imports torch: only the package's location is looked up.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

DETECTOR = "yolov4-tiny-strawberry.fp16.onnx"
DESCRIPTOR = "descriptor-32x32.onnx"
#: the shipped detector's embedding head (runtime/embedding.py): appearance from its own map
EMBEDDING_HEAD = "embedding-head-tiny.onnx"


def zoo_dir() -> Path:
    """The folder of the shipped models."""
    return Path(str(files("strawpick.models").joinpath("zoo")))


def shipped(name: str) -> Path:
    """The path of a shipped model file; FileNotFoundError naming what is there."""
    path = zoo_dir() / name
    if not path.is_file():
        there = sorted(p.name for p in zoo_dir().glob("*.onnx")) if zoo_dir().is_dir() else []
        raise FileNotFoundError(
            f"no shipped model {name!r} in {zoo_dir()} (there: {', '.join(there) or 'none'})"
        )
    return path

"""Training checkpoints: plain tensors, numbers and strings, written atomically.

A checkpoint is a dict that ``torch.load(path, weights_only=True)`` reads back (no pickled
modules or classes): ``format`` and ``version``, the model ``state_dict``, the optimizer state,
the schedule state (the step counter and the schedule's numbers), the EMA state, the training
config as plain data, the cfg text, a hash of the dataset, the class names, and the metrics so
far. It is written to a temporary file in the same folder and renamed over the target, so an
interruption never leaves a half-written ``last.pt``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

FORMAT = "strawpick.detector-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the file and the problem."""


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save_checkpoint(path: Path, state: Mapping[str, Any]) -> Path:
    """Save ``state`` (plain data only) atomically, with the format and version added."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        torch.save({"format": FORMAT, "version": VERSION, **state}, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True`` and check its format and version."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    state = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a strawpick detector checkpoint")
    if state.get("version") != VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {state.get('version')!r}, this strawpick reads {VERSION}"
        )
    return state


def dataset_hash(entries: list[tuple[str, str]]) -> str:
    """A short hash of (image path, label text) pairs: resuming on other data is refused."""
    h = hashlib.sha256()
    for image, labels in sorted(entries):
        h.update(image.encode())
        h.update(b"\0")
        h.update(labels.encode())
        h.update(b"\n")
    return h.hexdigest()[:16]

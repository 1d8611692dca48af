"""PyTorch checkpoints of a darknet network: state_dict, cfg text and a format version.

A plain dict that ``torch.load(path, weights_only=True)`` reads (no pickled modules):
``{"format": "strawpick.darknet", "format_version": 1, "cfg_text": str, "cfg_source": str,
"seen": int, "state_dict": {...}}``. The cfg travels inside, so a checkpoint alone rebuilds
its network.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from strawpick.models.cfg import parse_cfg
from strawpick.models.darknet import Darknet

FORMAT = "strawpick.darknet"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A file that is not a strawpick darknet checkpoint of a version this code reads."""


def checkpoint_dict(model: Darknet, seen: int = 0) -> dict[str, Any]:
    """The checkpoint contents of ``model`` (tensors moved to the CPU)."""
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "cfg_text": model.cfg_text,
        "cfg_source": model.cfg.source,
        "seen": int(seen),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }


def save_checkpoint(model: Darknet, path: str | Path, seen: int = 0) -> Path:
    path = Path(path)
    torch.save(checkpoint_dict(model, seen), path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checked checkpoint dict (loaded with ``weights_only=True``)."""
    data = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a {FORMAT} checkpoint")
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format_version {version!r}, this strawpick reads {FORMAT_VERSION}"
        )
    for key in ("cfg_text", "state_dict"):
        if key not in data:
            raise CheckpointError(f"{path}: missing {key!r}")
    return data


def load_checkpoint(path: str | Path) -> tuple[Darknet, int]:
    """Rebuild the network from a checkpoint; returns it (in eval mode) and ``seen``."""
    data = read_checkpoint(path)
    model = Darknet(parse_cfg(data["cfg_text"], str(data.get("cfg_source") or path)))
    model.load_state_dict(data["state_dict"], strict=True)
    return model.eval(), int(data.get("seen", 0))

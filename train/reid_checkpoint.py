"""Descriptor checkpoints: state_dicts, configs and a format version, loadable with
``torch.load(path, weights_only=True)`` (plain dicts, lists, numbers, strings and tensors).

Contents: ``format`` ("strawpick.descriptor"), ``format_version``, ``descriptor`` (the
:class:`DescriptorConfig` as a mapping), ``train`` (the training config as a mapping),
``identities`` (the training identities, classifier row order), ``epoch``, ``model``,
``classifier`` and ``optimizer`` state_dicts, ``metrics`` (the last validation scores) and
``best_map``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from strawpick.config import from_mapping
from strawpick.models.descriptor import Descriptor, DescriptorConfig

FORMAT = "strawpick.descriptor"
FORMAT_VERSION = 1


class DescriptorCheckpointError(ValueError):
    """A file that is not a descriptor checkpoint of a version this code reads."""


def save_descriptor_checkpoint(path: str | Path, **contents: Any) -> Path:
    """Write a checkpoint (written to a temporary name, then renamed: never half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": FORMAT, "format_version": FORMAT_VERSION, **contents}
    tmp = path.with_name(path.name + ".partial")
    torch.save(data, tmp)
    tmp.replace(path)
    return path


def read_descriptor_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checked checkpoint dict."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise DescriptorCheckpointError(f"{path}: no such checkpoint") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DescriptorCheckpointError(f"{path}: not a {FORMAT} checkpoint")
    if data.get("format_version") != FORMAT_VERSION:
        raise DescriptorCheckpointError(
            f"{path}: format_version {data.get('format_version')!r}, "
            f"this strawpick reads {FORMAT_VERSION}"
        )
    for key in ("descriptor", "model"):
        if key not in data:
            raise DescriptorCheckpointError(f"{path}: missing {key!r}")
    return data


def load_descriptor(path: str | Path) -> Descriptor:
    """The trained descriptor of a checkpoint, in eval mode, on the CPU."""
    data = read_descriptor_checkpoint(path)
    config = from_mapping(DescriptorConfig, data["descriptor"], f"{path}: descriptor")
    model = Descriptor(config)
    model.load_state_dict(data["model"])
    return model.eval()

"""benchmarks/remask_tiny_head.py: the re-masked stride-16 head predicts anchors 1 and 2 as the
old head did, the new anchor-0 slot predicts no object, every other layer is unchanged."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest
import torch

from strawpick.models.cfg import load_cfg
from strawpick.models.darknet import Darknet
from strawpick.models.weights import load_darknet_weights, save_darknet_weights
from strawpick.models.zoo import cfg_path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "remask_tiny_head.py"
_spec = importlib.util.spec_from_file_location("remask_tiny_head", SCRIPT)
remask = sys.modules.setdefault("remask_tiny_head", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(remask)


def _with_second_mask(tmp: Path, mask: str) -> Path:
    text = cfg_path("yolov4-tiny-strawberry").read_text()
    starts = [m.start() for m in re.finditer(r"mask = .*", text)]
    end = text.index("\n", starts[1])
    path = tmp / f"tiny-{mask.replace(',', '')}.cfg"
    path.write_text(text[: starts[1]] + f"mask = {mask}" + text[end:])
    return path


def test_remask_keeps_the_predictions_of_anchors_1_and_2(tmp_path: Path) -> None:
    torch.manual_seed(0)
    old_cfg, new_cfg = _with_second_mask(tmp_path, "1,2,3"), _with_second_mask(tmp_path, "0,1,2")
    old = Darknet(load_cfg(old_cfg)).eval()
    save_darknet_weights(old, tmp_path / "old.weights")
    remask.remask(str(new_cfg), str(tmp_path / "old.weights"), str(tmp_path / "new.weights"))
    new = Darknet(load_cfg(new_cfg)).eval()
    load_darknet_weights(new, tmp_path / "new.weights")
    x = torch.rand(1, 3, 128, 128)
    with torch.no_grad():
        a, b = old(x), new(x)
    torch.testing.assert_close(a[0], b[0])  # the stride-32 head: unchanged
    # (B, A, 5 + C, H, W): new slots 1, 2 are old slots 0, 1 (anchors 1 and 2)
    torch.testing.assert_close(b[1][:, 1:3], a[1][:, 0:2])
    assert float(b[1][:, 0, 4].max()) < -5  # slot 0's objectness logit: no object yet


def test_remask_refuses_a_cfg_without_the_new_mask(tmp_path: Path) -> None:
    old_cfg = _with_second_mask(tmp_path, "1,2,3")
    save_darknet_weights(Darknet(load_cfg(old_cfg)), tmp_path / "old.weights")
    with pytest.raises(SystemExit, match="expected a head with mask 0,1,2"):
        remask.remask(str(old_cfg), str(tmp_path / "old.weights"), str(tmp_path / "x.weights"))

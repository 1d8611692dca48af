"""The training log: a CSV row per step, evaluation rows, TensorBoard scalars, a progress bar.

Only the main process logs. On resume the CSV rows after the resumed step (written by the
interrupted run after its last checkpoint) are dropped, so the file tells one trajectory.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

STEP_FIELDS = (
    "step",
    "epoch",
    "lr",
    "loss",
    "box",
    "obj",
    "cls",
    "darknet_loss",
    "net_w",
    "net_h",
    "images_per_s",
)


def _truncate(path: Path, after_step: int) -> None:
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
        fields = rows[0].keys() if rows else None
    with path.open("w", newline="") as f:
        if fields is None:
            return
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        w.writerows(r for r in rows if int(r["step"]) <= after_step)


class RunLog:
    """CSV (``log.csv``, ``eval.csv``), TensorBoard (``tb/``) and tqdm for one run folder."""

    def __init__(
        self, out: Path, total_steps: int, start_step: int, tensorboard: bool, progress: bool
    ) -> None:
        self.out = out
        _truncate(out / "log.csv", start_step)
        _truncate(out / "eval.csv", start_step)
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(out / "tb"), purge_step=start_step + 1)
        self.bar = None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=total_steps, initial=start_step, unit="step", dynamic_ncols=True)

    def _append(self, name: str, row: Mapping[str, Any]) -> None:
        path = self.out / name
        new = not path.exists() or path.stat().st_size == 0
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)

    def step(self, row: Mapping[str, Any]) -> None:
        self._append("log.csv", {k: row[k] for k in STEP_FIELDS})
        if self.tb is not None:
            for k in ("lr", "loss", "box", "obj", "cls", "darknet_loss", "images_per_s"):
                self.tb.add_scalar(f"train/{k}", row[k], row["step"])
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(
                box=f"{row['box']:.3f}",
                obj=f"{row['obj']:.3f}",
                cls=f"{row['cls']:.3f}",
                lr=f"{row['lr']:.2e}",
                size=f"{row['net_w']}x{row['net_h']}",
            )

    def evaluation(self, step: int, metrics: Mapping[str, float]) -> None:
        self._append("eval.csv", {"step": step, **metrics})
        if self.tb is not None:
            for k, v in metrics.items():
                self.tb.add_scalar(f"eval/{k}", v, step)
        if self.bar is not None:
            self.bar.write(f"step {step}: " + ", ".join(f"{k} {v:.4f}" for k, v in metrics.items()))

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
        if self.bar is not None:
            self.bar.close()

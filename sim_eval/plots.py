"""PNG figures from episode records and reports (matplotlib, Agg backend, no display needed).

- :func:`plot_trajectory`: the gripper tip's 3D path of one episode with its projection on the
  xy plane (the paper's Fig. 10, right column): blue the path, green the projection.
- :func:`plot_accuracy`: distributions of the positional error between the planned P1 and the
  true berry tip, ripe and unripe (the paper's Fig. 12(b)).
- :func:`plot_obstacles`: whole-process success against the number of obstacles in each layer,
  one line per method with 95% Wilson intervals.
- :func:`write_video`: a GIF or MP4 of an episode's camera frames (imageio).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from strawpick.sim_eval.judge import LAYERS


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(record: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 10: record['trajectory'] rows (t, x, y, z) in the arm frame, metres -> mm plot."""
    plt = _pyplot()
    traj = np.asarray(record.get("trajectory") or [], dtype=np.float64).reshape(-1, 4)
    if len(traj) < 2:
        raise ValueError(f"episode {record.get('id')}: no gripper trajectory recorded")
    xyz = traj[:, 1:] * 1000.0
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color="tab:blue", lw=1.5, label="gripper tip")
    floor = float(xyz[:, 2].min()) - 10.0
    ax.plot(
        xyz[:, 0],
        xyz[:, 1],
        np.full(len(xyz), floor),
        color="tab:green",
        lw=1.0,
        label="xy projection",
    )
    target = record.get("target_start")
    if target is not None:
        t = np.asarray(target) * 1000.0
        ax.scatter([t[0]], [t[1]], [t[2]], color="red", s=40, label="target tip (start)")
    outcome = record.get("outcome") or {}
    verdict = "success" if outcome.get("success") else f"failed: {outcome.get('failed_step')}"
    ax.set_title(f"{record.get('id')}\n{verdict}", fontsize=9)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.legend(fontsize=7, loc="upper left")
    out = Path(path)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_accuracy(records: Sequence[Mapping[str, Any]], path: str | Path, title: str = "") -> Path:
    """Fig. 12(b): histograms of |P1 - true tip| in mm for ripe and unripe berries."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    bins = np.linspace(0, 30, 31)
    for cls, colour in (("ripe", "tab:red"), ("unripe", "tab:green")):
        errs = [
            1000 * e["error"] for r in records for e in r.get("p1_errors") or [] if e["cls"] == cls
        ]
        if errs:
            label = f"{cls}: mean {np.mean(errs):.1f} mm (n={len(errs)})"
            ax.hist(np.clip(errs, 0, 30), bins=bins, alpha=0.6, color=colour, label=label)
    ax.set_xlabel("positional error |P1 - true tip| [mm]")
    ax.set_ylabel("berries")
    ax.set_title(title or "Positional accuracy", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    out = Path(path)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_obstacles(report: Mapping[str, Any], path: str | Path) -> Path:
    """Whole-process success vs obstacles per layer, methods as lines, Wilson error bars."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for ax, layer in zip(axes, LAYERS, strict=True):
        for i, (method, body) in enumerate(report["methods"].items()):
            cells = body["by_obstacles"].get(layer, {})
            xs = sorted(int(k) for k in cells)
            if not xs:
                continue
            rates = [cells[str(x)]["rate"] or 0.0 for x in xs]
            lo = [max(0.0, r - cells[str(x)]["ci95"][0]) for r, x in zip(rates, xs, strict=True)]
            hi = [max(0.0, cells[str(x)]["ci95"][1] - r) for r, x in zip(rates, xs, strict=True)]
            shift = (i - 1.5) * 0.06
            ax.errorbar(
                np.array(xs) + shift, rates, yerr=[lo, hi], marker="o", capsize=3, label=method
            )
        ax.set_title(f"{layer} layer", fontsize=10)
        ax.set_xlabel("obstacles in the layer")
        ax.set_ylim(-0.05, 1.05)
    axes[0].set_ylabel("whole-process success")
    if axes[-1].get_legend_handles_labels()[0]:
        axes[-1].legend(fontsize=8)
    out = Path(path)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """(H, W, 3) uint8 RGB frames -> a GIF (by suffix .gif) or an MP4 (needs imageio-ffmpeg)."""
    import imageio.v3 as iio

    if not frames:
        raise ValueError(f"{path}: no frames to write")
    out = Path(path)
    if out.suffix.lower() == ".gif":
        iio.imwrite(out, np.stack(frames), duration=1000.0 / fps, loop=0)
    else:
        iio.imwrite(out, np.stack(frames), fps=fps)
    return out


def write_figures(
    records: Sequence[Mapping[str, Any]],
    report: Mapping[str, Any],
    out_dir: str | Path,
    n_trajectories: int = 3,
) -> list[Path]:
    """Every figure of a run into ``out_dir``: obstacles, accuracy, a few trajectories (the
    first successes and failures of the paper's method, else of any method)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    judged = [r for r in records if r.get("outcome") and len(r.get("trajectory") or ()) >= 2]
    preferred = [r for r in judged if r["method"] == "hybrid"] or judged
    # every method sees the same scenes and first looks: one method's records, no duplicates
    one = preferred[0]["method"] if preferred else None
    paths = [
        plot_obstacles(report, out / "success_vs_obstacles.png"),
        plot_accuracy(
            [r for r in records if r.get("method") == one],
            out / "positional_accuracy.png",
            title=f"Positional accuracy, first look of each scene ({one})",
        ),
    ]
    chosen = [r for r in preferred if r["outcome"]["success"]][: n_trajectories - 1]
    chosen += [r for r in preferred if not r["outcome"]["success"]][:1]
    for r in chosen:
        name = r["id"].replace("/", "_")
        paths.append(plot_trajectory(r, out / f"trajectory_{name}.png"))
    return paths

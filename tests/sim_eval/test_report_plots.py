"""The report's PNG figures and the optional episode video."""

import numpy as np
import pytest

from strawpick.sim_eval.plots import plot_trajectory, write_figures, write_video
from strawpick.sim_eval.report import build_report

PNG = b"\x89PNG"


def _rec(i, method, success):
    t = np.linspace(0, 5, 30)
    traj = np.stack([t, 0.01 * np.sin(t), 0.3 + 0.001 * t, 0.25 + 0.02 * t], 1).tolist()
    return {
        "id": f"{method}/{i}",
        "method": method,
        "trajectory": traj,
        "target_start": [0.0, 0.3, 0.33],
        "p1_errors": [
            {"cls": "ripe", "error": 0.006 + 0.001 * i},
            {"cls": "unripe", "error": 0.01},
        ],
        "outcome": {
            "steps": {
                "before_separation": True,
                "stage1": True,
                "stage2": success,
                "stage3": True if success else None,
                "detachment": True if success else None,
            },
            "obstacles": {"bottom": i % 2, "central": 1 + i % 3, "top": 0},
            "success": success,
            "failed_step": None if success else "stage2",
            "reason": None if success else "inaccurate_drag",
            "cycle_time": 6.0,
        },
    }


def test_every_figure_is_a_png(tmp_path):
    recs = [_rec(i, m, i % 3 != 0) for m in ("look_once", "hybrid") for i in range(6)]
    report = build_report(recs, {"suite": "t", "methods": ["look_once", "hybrid"]})
    paths = write_figures(recs, report, tmp_path)
    names = {p.name for p in paths}
    assert {"success_vs_obstacles.png", "positional_accuracy.png"} <= names
    assert sum(n.startswith("trajectory_") for n in names) == 3
    for p in paths:
        assert p.read_bytes()[:4] == PNG and p.stat().st_size > 5000


def test_trajectory_needs_points_and_video_writes_a_gif(tmp_path):
    with pytest.raises(ValueError, match="no gripper trajectory"):
        plot_trajectory({"id": "x", "trajectory": []}, tmp_path / "t.png")
    frames = [np.full((24, 32, 3), 40 * k, np.uint8) for k in range(4)]
    gif = write_video(frames, tmp_path / "ep.gif", fps=5)
    assert gif.read_bytes()[:3] == b"GIF"

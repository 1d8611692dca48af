"""Simulator speed: real-time factors of a 10-berry scene, physics only and with RGB-D at 15 Hz.

    python benchmarks/bench_sim.py [--seconds 5] [--seed 0] [--old main | --old none]

Prints the real-time factor (simulated seconds per wall second) of

* bare MuJoCo stepping (``mj_step`` in a loop: the baseline, same process),
* the World with the simulated arm and gripper controllers running (goal: >= 20x, and at
  least 0.75 of bare ``mj_step``),
* the same plus a D435 frame (colour + depth with noise) grabbed at 15 Hz (goal: >= 1x),

and the ratio of each to the baseline. The arm moves back and forth under the cluster so that
the servo and contact paths are exercised.

The first two are timed as ``--seconds`` of simulated time cut into short runs of ``--chunk``
steps, a bare run and a world run in turn on the same scene (the bare one on a copy of the
world's state): ``best`` is the real-time factor of the fastest run of each (on a shared host
other processes only ever add time, so the fastest run is the code's own cost) and
``overall`` the whole time's. The ratio to bare is taken between the best runs.

``--old REV`` (default ``main``) first runs this same benchmark over a ``git archive`` of the
packages of the git revision REV, in a subprocess, so the old world's factors print beside the
new ones from the same run on the same host, with the new world's bare speed over the old one's
(the issue's limit: at least 0.5). ``--old none`` skips it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from strawpick.runtime.control.kinematics import inverse  # noqa: E402
from strawpick.sim_eval.camera import SimCamera  # noqa: E402
from strawpick.sim_eval.robot import SimArm, SimClock, SimGripper  # noqa: E402
from strawpick.sim_eval.scenario import ScenarioConfig, generate  # noqa: E402
from strawpick.sim_eval.world import World  # noqa: E402


def ten_berry_world(seed: int) -> World:
    cfg = ScenarioConfig(layer_counts=(1, 2, 1), n_background=5)
    scn = generate("cluster", seed, cfg)
    return World(scn)


def interleaved(world: World, seconds: float, chunk: int) -> dict[str, float]:
    """Bare ``mj_step`` and the world with arm and gripper controllers, ``seconds`` of each in
    alternating runs of ``chunk`` steps -> best and overall real-time factors of both."""
    arm = SimArm(world)
    SimGripper(world)
    m, d = world.model, mujoco.MjData(world.model)
    c = world.berry_box(world.scenario.target).center
    points = [c + [0.04, 0.0, -0.06], c + [-0.04, 0.0, -0.06]]
    runs = max(1, int(round(seconds / (chunk * m.opt.timestep))))
    bare, stepped, legs = [], [], 0
    for _ in range(runs):
        mujoco.mj_copyData(d, m, world.data)  # the same scene, arm as it is now
        t0 = time.perf_counter()
        for _ in range(chunk):
            mujoco.mj_step(m, d)
        bare.append(time.perf_counter() - t0)
        if not arm.is_moving():
            arm.move_joints(inverse(arm.cfg, points[legs % 2], near=arm.joints().q), 0.5)
            legs += 1
        t0 = time.perf_counter()
        world.step(chunk)
        stepped.append(time.perf_counter() - t0)
    run_s = chunk * m.opt.timestep
    return {
        "bare": run_s / min(bare),
        "bare_overall": runs * run_s / sum(bare),
        "controllers": run_s / min(stepped),
        "controllers_overall": runs * run_s / sum(stepped),
    }


def rgbd_loop(world: World, seconds: float, fps: float) -> float:
    """The world with controllers and a D435 frame grabbed every 1 / fps s -> real-time
    factor of one continuous run (rendering dominates it)."""
    arm, clock = SimArm(world), SimClock(world)
    SimGripper(world)
    camera = SimCamera(world)
    c = world.berry_box(world.scenario.target).center
    points = [c + [0.04, 0.0, -0.06], c + [-0.04, 0.0, -0.06]]
    t_start = world.time
    t0 = time.perf_counter()
    k = 0
    while world.time - t_start < seconds:
        if not arm.is_moving():
            arm.move_joints(inverse(arm.cfg, points[k % 2], near=arm.joints().q), 0.5)
            k += 1
        clock.sleep(1.0 / fps)
        camera.grab()
    elapsed = time.perf_counter() - t0
    camera.close()
    return (world.time - t_start) / elapsed


#: package folder -> import name, as pyproject.toml maps them
PACKAGES = {
    "strawpick": "strawpick",
    "models": "strawpick/models",
    "datasets": "strawpick/datasets",
    "train": "strawpick/train",
    "export": "strawpick/export",
    "runtime": "strawpick/runtime",
    "sim_eval": "strawpick/sim_eval",
    "configs": "strawpick/configs",
}


def run_old(rev: str, args: list[str]) -> str:
    """This benchmark (with the options ``args``) of revision ``rev``'s world, in a subprocess
    whose ``strawpick`` is that revision's packages -> its printed output."""
    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        archive = Path(tmp) / "old.tar"
        folders = list(PACKAGES)
        subprocess.run(["git", "archive", "-o", str(archive), rev, *folders], cwd=repo, check=True)
        src, root = Path(tmp) / "src", Path(tmp) / "root"
        with tarfile.open(archive) as tar:
            tar.extractall(src, filter="data")
        for folder, name in PACKAGES.items():
            if (src / folder).exists():
                (root / name).parent.mkdir(parents=True, exist_ok=True)
                (root / name).symlink_to(src / folder, target_is_directory=True)
        env = {**os.environ, "PYTHONPATH": str(root)}
        cmd = [sys.executable, str(Path(__file__).resolve()), "--old", "none", *args]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tmp)
        if done.returncode:
            return f"old world ({rev}) failed:\n{done.stderr[-2000:]}"
        return done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per loop")
    parser.add_argument("--chunk", type=int, default=10, help="physics steps per timed run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--old", default="main", help="git revision of the old world to compare, or 'none'"
    )
    args, _ = parser.parse_known_args()
    old: dict[str, float] = {}
    if args.old != "none":
        print(f"== old world ({args.old})")
        out = run_old(args.old, ["--seconds", str(args.seconds), "--chunk", str(args.chunk)])
        print(out, end="")
        for line in out.splitlines():
            if line.startswith("factors:"):
                old = {k: float(v) for k, v in (f.split("=") for f in line.split()[1:])}
        print("== new world (this tree)")
    world = ten_berry_world(args.seed)
    print(
        f"scene: {len(world.berry_ids)} berries, nv={world.model.nv}, "
        f"timestep={world.timestep * 1000:.0f} ms ({sys.modules[World.__module__].__file__})"
    )
    rtf = interleaved(world, args.seconds, args.chunk)
    rgbd = rgbd_loop(ten_berry_world(args.seed), min(args.seconds, 3.0), 15.0)
    base = rtf["bare"]
    print(f"{'run':<28}{'best run':>12}{'overall':>12}{'best vs bare':>15}")
    for name, key, goal, ratio_goal in (
        ("bare mj_step (baseline)", "bare", None, None),
        ("world + arm + gripper", "controllers", 20.0, 0.75),
    ):
        best, overall = rtf[key], rtf[f"{key}_overall"]
        marks = []
        if goal is not None:
            marks.append("goal met" if best >= goal else f"below goal {goal:g}x")
        if ratio_goal is not None:
            ok = best / base >= ratio_goal
            marks.append(f"ratio {'met' if ok else 'below'} {ratio_goal:g}")
        mark = ("  " + ", ".join(marks)) if marks else ""
        print(f"{name:<28}{best:>11.1f}x{overall:>11.1f}x{best / base:>14.2f}x{mark}")
    mark = "  goal met" if rgbd >= 1.0 else "  below goal 1x"
    print(f"{'... + RGB-D at 15 Hz':<28}{'':>12}{rgbd:>11.1f}x{'':>15}{mark}")
    print(f"factors: bare={base:.4g} controllers={rtf['controllers']:.4g} rgbd={rgbd:.4g}")
    if old:
        print(
            f"new / old world, bare mj_step: {base / old['bare']:.2f}; with controllers: "
            f"{rtf['controllers'] / old['controllers']:.2f} (the issue's limit: at least 0.5)"
        )
    print(f"(CPU threads: {os.cpu_count()}, load average: {np.round(os.getloadavg(), 2).tolist()})")


if __name__ == "__main__":
    main()

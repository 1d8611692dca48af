"""Recording an episode's ground truth for the judge: checkpoints, looks, trajectory.

The :class:`Recorder` watches the world through three thin wrappers the runner puts between the
picking runtime and the simulated devices: :class:`RecordingClock` (a ground-truth sample after
every sleep, i.e. every control period), :class:`RecordingGripper` (when the fingers open and
close) and :class:`RecordingPerception` (every snapshot, matched to ground-truth berries). The
runtime's own calls pass through unchanged; nothing it believes is used to judge it.

"Inside the gripper" is decided here from geometry, for the target and for obstacles alike: the
berry's centre lies within the ring's radius (the cavity's when it is larger) of the gripper's
axis, below the ring plane and above the cavity's floor (``cavity_depth`` under the cutter).
Checkpoint times follow :mod:`strawpick.sim_eval.judge`.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from strawpick.runtime.control.stream import as_stream
from strawpick.runtime.hardware import Clock, Gripper, GripperState, LookStream, PerceptionSource
from strawpick.sim_eval.judge import BerryTruth, Checkpoint, Look, Trace
from strawpick.types import Box3D, Snapshot

if TYPE_CHECKING:
    from strawpick.sim_eval.world import World

TRAJECTORY_PERIOD = 0.1  # s between recorded tip positions
MATCH_RADIUS = 0.03  # m: a perceived berry is the ground-truth berry nearest its centre


class EpisodeTimeout(RuntimeError):
    """The episode ran past its simulation-time cap."""


class Recorder:
    """Ground truth of one episode around target ``target`` (a world berry id)."""

    def __init__(
        self,
        world: World,
        target: int,
        layers: dict[int, str | None],
        visible: dict[int, float],
        max_time: float,
    ) -> None:
        self.world, self.target, self.max_time = world, target, max_time
        self.others = [b for b in world.berry_ids if b != target]
        box = world.berry_box(target)
        self.start_center = box.center.copy()
        verts = world.berry_vertices(target)
        self.start_tip = verts[np.argmin(verts[:, 2])].copy()
        self.bottom0, self.top0 = box.bottom_z, box.top_z
        self.first_look_center: np.ndarray | None = None
        self.berries = tuple(
            BerryTruth(
                id=b,
                cls=world.berry_class(b),
                layer=layers.get(b),
                distance_xy=float(np.hypot(*(world.berry_center(b)[:2] - box.center[:2]))),
                same_truss=world.truss_of(b) == world.truss_of(target),
                visible=float(visible.get(b, 1.0)),
            )
            for b in world.berry_ids
        )
        self.looks: list[Look] = []
        self.checkpoints: dict[str, Checkpoint] = {}
        self.trajectory: list[list[float]] = []
        self.opened = False
        self.events: list[str] = []
        self._speeds: deque[tuple[float, float]] = deque(maxlen=60)
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=200)
        self._peak: Checkpoint | None = None
        self._closes: list[tuple[float, float, dict[str, Checkpoint]]] = []
        self._peak_z = -np.inf
        self.cut_at: float | None = None  # [s] the robot's detach command (set after the pick)
        self._next_traj = 0.0
        self.sample()

    # --- ground truth -------------------------------------------------------------------------

    def inside(self, berry: int) -> bool:
        """The berry's centre is inside the gripper: under the ring plane, within the open
        ring's radius for the first 15 mm below it, within the cavity's radius deeper down,
        above the cavity's floor."""
        w = self.world
        c, tip = w.berry_center(berry), w.tip()
        g = w.cfg.gripper
        below = float(tip[2] - c[2])
        floor = -g.cutter_z + g.cavity_depth + 0.005
        if not 0.0 < below < floor:
            return False
        radius = max(w.ring_radius(), g.r_gri) if below < 0.015 else g.cavity_radius
        return bool(np.hypot(*(c[:2] - tip[:2])) < radius)

    def captured(self) -> tuple[int, ...]:
        return tuple(b for b in self.others if not self.world.is_cut(b) and self.inside(b))

    def state(self, name: str, reached: bool = True) -> Checkpoint:
        w, t = self.world, self.target
        box = w.berry_box(t)
        tip = w.tip()
        if name == "stage1":
            tip_pt = w.berry_vertices(t)
            low = tip_pt[np.argmin(tip_pt[:, 2])]
            inside = bool(np.hypot(*(low[:2] - tip[:2])) < max(w.ring_radius(), 1e-3))
        else:
            inside = self.inside(t)
        ref = self.first_look_center if self.first_look_center is not None else self.start_center
        now = w.time
        speed = max((s for ts, s in self._speeds if ts >= now - 1.0), default=0.0)
        return Checkpoint(
            name=name,
            t=now,
            captured=self.captured(),
            target_inside=inside,
            target_speed=float(speed),
            target_rise=float(box.center[2] - self.start_center[2]),
            target_moved=float(np.linalg.norm(box.center - ref)),
            in_layer=self._in_bottom_layer(box) if name == "stage1" else (),
            reached=reached,
        )

    def _in_bottom_layer(self, target: Box3D) -> tuple[int, ...]:
        out = []
        for b in self.others:
            c = self.world.berry_center(b)
            below = target.bottom_z - 0.08 <= c[2] < target.bottom_z
            if below and np.hypot(*(c[:2] - target.center[:2])) < 2 * self.world.cfg.gripper.r_gri:
                out.append(b)
        return tuple(out)

    def sample(self) -> None:
        """Called after every sleep: trajectory, target speed, checkpoints by height."""
        w = self.world
        now, tip = w.time, w.tip()
        self._speeds.append((now, w.berry_speed(self.target)))
        self._history.append((now, w.berry_box(self.target).bottom_center))
        if now >= self._next_traj:
            self.trajectory.append([round(now, 4), *(round(float(v), 5) for v in tip)])
            self._next_traj = now + TRAJECTORY_PERIOD
        if self.opened:
            has1, has2 = "stage1" in self.checkpoints, "stage2" in self.checkpoints
            ring_open = w.ring_radius() >= 0.9 * w.cfg.gripper.r_gri
            if not has1 and ring_open and tip[2] >= self.bottom0 - 0.003:
                self.checkpoints["stage1"] = self.state("stage1")
            elif has1 and not has2 and tip[2] >= self.top0:
                self.checkpoints["stage2"] = self.state("stage2")
            if tip[2] > self._peak_z + 0.002:
                self._peak_z = float(tip[2])
                self._peak = self.state("peak", reached=False)
        if now > self.max_time:
            raise EpisodeTimeout(f"episode ran past {self.max_time:.0f} s of simulation time")

    def on_open(self) -> None:
        self.opened = True

    def on_close(self) -> None:
        """Remember the state at every close after the fingers opened; :meth:`finish` takes
        the last one made at the top (the detach), not a retreat's close further down."""
        if not self.opened:
            return
        tip_z = float(self.world.tip()[2])
        states = {n: self.state(n) for n in ("stage1", "stage2", "stage3")}
        self._closes.append((self.world.time, tip_z, states))

    def on_snapshot(self, snap: Snapshot) -> None:
        w = self.world
        truth = {b: w.berry_center(b) for b in w.berry_ids if not w.is_cut(b)}
        detected = sorted(
            {m for m in (_nearest(b.box.center, truth) for b in snap.berries) if m is not None}
        )
        error = None
        if snap.target is not None:
            true_bottom = self._bottom_at(snap.timestamp)
            error = float(np.linalg.norm(snap.target.box.bottom_center - true_bottom))
            if not snap.target_stale and self.first_look_center is None:
                self.first_look_center = w.berry_center(self.target)
        inside = tuple(b for b in w.berry_ids if not w.is_cut(b) and self.inside(b))
        self.looks.append(
            Look(
                t=float(snap.timestamp),
                target_error=error,
                target_stale=bool(snap.target_stale),
                detected=tuple(detected),
                inside=inside,
            )
        )

    def _bottom_at(self, t: float) -> np.ndarray:
        best = self._history[0][1]
        for ts, bottom in self._history:
            if ts <= t + 1e-9:
                best = bottom
        return best

    def finish(
        self,
        cut: bool,
        held: bool,
        clamped: tuple[int, ...],
        calibration_error: float,
        t_start: float,
        t_end: float,
        cut_at: float | None = None,
    ) -> Trace:
        """The trace. The stage-3 checkpoint is the close the robot cut with: the first close
        at or after ``cut_at`` [s], the time of its "cut" event (the detach command, not a
        judgement of success). Without one (the robot gave up) it is the last close at the
        highest tip reached (within 10 mm), a retreat's close further down never; a
        checkpoint never reached gets the state at the highest tip. (The cut can come well
        under the highest tip: after a recovery lowered the gripper and separated again, or
        after a rise that overshot.)"""
        if cut_at is not None:
            top = [st for t, _, st in self._closes if t >= cut_at - 1e-9][:1]
        else:
            top = [st for _, z, st in self._closes if z >= self._peak_z - 0.01]
        found = dict(self.checkpoints)
        if top:
            for name, cp in top[-1].items():
                found.setdefault(name, cp)
        cps = []
        for name in ("stage1", "stage2", "stage3"):
            if name in found:
                cps.append(found[name])
            else:
                base = self._peak or self.state(name, reached=False)
                cps.append(Checkpoint(**{**base.__dict__, "name": name, "reached": False}))
        return Trace(
            target_id=self.target,
            berries=self.berries,
            looks=tuple(self.looks),
            checkpoints=tuple(cps),
            cut=cut,
            held=held,
            clamped_other=clamped,
            calibration_error=calibration_error,
            events=tuple(self.events),
            t_start=t_start,
            t_end=t_end,
        )


def _nearest(point: np.ndarray, truth: dict[int, np.ndarray]) -> int | None:
    best, best_d = None, MATCH_RADIUS
    for b, c in truth.items():
        d = float(np.linalg.norm(point - c))
        if d < best_d:
            best, best_d = b, d
    return best


class RecordingClock:
    """A Clock that samples the recorder after every sleep."""

    def __init__(self, clock: Clock, recorder: Recorder) -> None:
        self._clock, self._rec = clock, recorder

    def now(self) -> float:
        return self._clock.now()

    def sleep(self, seconds: float) -> None:
        self._clock.sleep(seconds)
        self._rec.sample()


class RecordingGripper:
    """A Gripper that tells the recorder when the fingers open and close."""

    def __init__(self, gripper: Gripper, recorder: Recorder) -> None:
        self._g, self._rec = gripper, recorder

    def open(self, wide: bool = False) -> None:
        self._g.open(wide)
        self._rec.on_open()

    def close(self) -> None:
        self._rec.on_close()
        self._g.close()

    def state(self) -> GripperState:
        return self._g.state()


class RecordingPerception:
    """A look stream (:class:`~strawpick.runtime.hardware.LookStream`) that shows every
    snapshot it hands over to the recorder, and keeps the first.

    ``source`` is a LookStream or a plain PerceptionSource (then every look blocks, see
    :func:`~strawpick.runtime.control.stream.as_stream`). With ``frames`` (a list) and a
    ``camera``, it also grabs the camera's colour image at every snapshot (for episode videos)."""

    def __init__(
        self,
        source: PerceptionSource | LookStream,
        recorder: Recorder,
        camera: Any = None,
        frames: list[np.ndarray] | None = None,
    ) -> None:
        self._src, self._rec = as_stream(source), recorder
        self._camera, self._frames = camera, frames
        self.first: Snapshot | None = None

    def request(self) -> None:
        self._src.request()

    def poll(self) -> Snapshot | None:
        snap = self._src.poll()
        return None if snap is None else self._record(snap)

    def snapshot(self) -> Snapshot:
        return self._record(self._src.snapshot())

    def _record(self, snap: Snapshot) -> Snapshot:
        if self.first is None:
            self.first = snap
        self._rec.on_snapshot(snap)
        if self._frames is not None and self._camera is not None:
            self._frames.append(self._camera.grab().color.copy())
        return snap

    def set_target(self, track_id: int | None) -> None:
        self._src.set_target(track_id)

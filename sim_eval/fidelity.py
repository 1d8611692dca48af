"""Fidelity of the simulated world: each physical figure measured from the built model.

Every function here measures one figure from a :class:`strawpick.sim_eval.world.World` (never
from the config that built it), so the fidelity report and the tests check the physics MuJoCo
actually runs against the reference each figure is meant to match.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strawpick.sim_eval.world import World


def clear_aperture(world: World, tilt: float | None = None) -> float:
    """Clear aperture [m] of the ring: twice the smallest distance from the gripper's axis to a
    finger's inner surface at the finger tops, read from the built model's finger capsules.

    ``tilt`` [rad] sets every finger's hinge (default: the open ring, ``tilt(r_gri)``); the
    fingers' poses are computed by MuJoCo's forward kinematics on a copy of the state, so the
    world is not advanced or changed.
    """
    import mujoco

    m, g = world.model, world.cfg.gripper
    d = mujoco.MjData(m)
    d.qpos[:] = world.data.qpos
    d.qpos[world.finger_qpos] = g.tilt(g.r_gri) if tilt is None else tilt
    mujoco.mj_kinematics(m, d)
    axis = d.site_xpos[m.site("tip").id][:2]
    gaps = []
    for k in range(g.n_fingers):
        gid = m.geom(f"finger{k}").id
        radius, half = float(m.geom_size[gid, 0]), float(m.geom_size[gid, 1])
        along = half * d.geom_xmat[gid].reshape(3, 3)[:, 2]
        ends = (d.geom_xpos[gid] + along, d.geom_xpos[gid] - along)
        top = max(ends, key=lambda p: p[2])  # the finger's free end (MuJoCo's z may point down)
        gaps.append(float(np.hypot(*(top[:2] - axis))) - radius)
    return 2 * min(gaps)


def pedicel_pendulum(world: World, berry: int) -> tuple[float, float, float]:
    """(I_pivot [kg m^2], m g L + k [N m/rad], mass [kg]) of ``berry`` and its pedicel as one
    rigid compound pendulum about the branch node, from the built model's masses, centres and
    inertias at the current state (the reference a kicked berry's swing is compared with)."""
    m, d = world.model, world.data
    ped, body = world._ped[berry][0], world._body[berry]
    jnt = m.joint(f"ped{berry}_0").id
    pivot, axis = d.xanchor[jnt], np.array([1.0, 0.0, 0.0])
    inertia, restoring, mass = 0.0, float(m.jnt_stiffness[jnt]), 0.0
    for b in (ped, body):
        r = d.xipos[b] - pivot
        rot = d.ximat[b].reshape(3, 3)
        local = rot.T @ axis
        mb = float(m.body_mass[b])
        inertia += float(local @ (m.body_inertia[b] * local)) + mb * float(r[1] ** 2 + r[2] ** 2)
        restoring += mb * float(-r[2]) * 9.81
        mass += mb
    return inertia, restoring, mass


def kick_response(
    world: World, berry: int, speed: float = 0.05, seconds: float = 3.0
) -> tuple[np.ndarray, np.ndarray]:
    """Kick ``berry`` along y at ``speed`` [m/s] and record (T,) times [s] and (T,) its
    calyx's y displacement [m] from where it hung, every physics step for ``seconds``."""
    dof = world._free_dof[berry]
    start = world.berry_pose(berry)[0][1]
    world.data.qvel[dof + 1] += speed
    times, ys = [], []
    for _ in range(int(round(seconds / world.timestep))):
        world.step()
        times.append(world.time)
        ys.append(world.berry_pose(berry)[0][1] - start)
    return np.array(times), np.array(ys)


def period_and_damping(times: np.ndarray, x: np.ndarray, n_peaks: int = 6) -> tuple[float, float]:
    """(period [s], damping ratio) of a decaying oscillation ``x`` (T,) sampled at ``times``
    (T,): the period from the mean spacing of successive extrema (half-periods), the damping
    ratio by logarithmic decrement over up to ``n_peaks`` successive extrema of alternating
    sign (the decrement per period is twice that per half-period)."""
    x = x - float(np.mean(x[len(x) // 2 :]))  # about the final rest position
    inner = slice(1, -1)
    is_max = (x[inner] > x[:-2]) & (x[inner] >= x[2:]) & (x[inner] > 0)
    is_min = (x[inner] < x[:-2]) & (x[inner] <= x[2:]) & (x[inner] < 0)
    idx = np.flatnonzero(is_max | is_min) + 1
    if len(idx) < 3:
        raise ValueError(f"period_and_damping: only {len(idx)} extrema in {len(x)} samples")
    idx = idx[:n_peaks]
    period = 2 * float(np.mean(np.diff(times[idx])))
    peaks = np.abs(x[idx])
    delta = 2 * float(np.mean(np.log(peaks[:-1] / peaks[1:])))
    return period, delta / float(np.sqrt(4 * np.pi**2 + delta**2))


def hold_aside(
    world: World, pushed: int, offset: np.ndarray, watch: int, seconds: float = 2.0
) -> float:
    """Displacement [m] of berry ``watch`` once berry ``pushed`` is held ``offset`` (3,) [m]
    from where it hung, as a hand would hold it: a stiff spring-damper on the pushed berry's
    calyx, ramped in over 0.5 s, then ``seconds`` to settle. Restores no state."""
    body = world._body[pushed]
    start = world.berry_pose(pushed)[0]
    watched = world.berry_pose(watch)[0]
    mass = float(world.model.body_mass[body])
    omega = 2 * np.pi * 8.0  # an 8 Hz hand, well above the plant's swings
    t0 = world.time

    def hand(w: World) -> None:
        ramp = min(1.0, (w.time - t0) / 0.5)
        goal = start + ramp * np.asarray(offset)
        pos, vel = w.berry_pose(pushed)[0], w.data.cvel[body, 3:]
        w.data.xfrc_applied[body, :3] = mass * (omega**2 * (goal - pos) - 2 * omega * vel)

    world.hooks.append(hand)
    try:
        world.run(0.5 + seconds)
    finally:
        world.hooks.remove(hand)
        world.data.xfrc_applied[body, :3] = 0.0
    return float(np.linalg.norm(world.berry_pose(watch)[0] - watched))


# --- the report -----------------------------------------------------------------------------

#: (length, mass, pedicel) [m, kg, m] of the berries whose swing is measured: large, medium and
#: small ripe, a large and a small unripe
SWING_SIZES: tuple[tuple[float, float, float], ...] = (
    (0.040, 0.025, 0.08),
    (0.035, 0.020, 0.05),
    (0.025, 0.012, 0.03),
    (0.030, 0.0085, 0.06),
    (0.015, 0.0017, 0.04),
)


@dataclass(frozen=True)
class Figure:
    """One measured figure against its stated range [lo, hi] and the range's source."""

    name: str
    value: float
    unit: str
    lo: float
    hi: float
    source: str

    @property
    def passed(self) -> bool:
        return self.lo <= self.value <= self.hi


def _lone_berry(length: float, mass: float, pedicel: float, zeta: float) -> World:
    """One berry whose branch node hangs 10 mm under the crown (a still node)."""
    from strawpick.sim_eval import scenario as S
    from strawpick.sim_eval.world import WorldConfig

    berry = S.Placement(
        0.0, 0.35, 0.45 - pedicel, length=length, mass=mass, peduncle=pedicel, damping_ratio=zeta
    )
    return World(S.custom([berry]), WorldConfig(settle_s=0.5))


def swing_figures(sizes: tuple = SWING_SIZES) -> list[Figure]:
    """Natural period / compound pendulum and measured / set damping ratio for each size."""
    from strawpick.sim_eval.plant import DAMPING_RATIO

    zetas = np.linspace(DAMPING_RATIO[0], DAMPING_RATIO[1], len(sizes))
    out = []
    for (length, mass, pedicel), zeta in zip(sizes, zetas, strict=True):
        world = _lone_berry(length, mass, pedicel, float(zeta))
        inertia, restoring, _ = pedicel_pendulum(world, 0)
        reference = 2 * np.pi * np.sqrt(inertia / restoring)
        period, measured = period_and_damping(*kick_response(world, 0, 0.03, 3.0))
        natural = period * np.sqrt(1 - measured**2)
        tag = f"{length * 1000:.0f} mm, {mass * 1000:.1f} g, pedicel {pedicel * 1000:.0f} mm"
        out.append(
            Figure(
                f"swing period / compound pendulum ({tag}; T0 {reference:.3f} s)",
                natural / reference,
                "",
                0.93,
                1.07,
                "compound pendulum about a still branch node, 2 pi sqrt(I / (m g L + k)); the "
                "node hangs 10 mm under the crown and moves a little with the berry (the "
                "lighter the berry, the more: +5% at 1.7 g)",
            )
        )
        out.append(
            Figure(
                f"damping ratio, measured / set {zeta:.3f} ({tag})",
                measured / zeta,
                "",
                0.8,
                1.2,
                "set from plant.DAMPING_RATIO 0.08-0.20 (Villibor et al. 2016, coffee fruit-stem)",
            )
        )
    return out


def _pair(layer: str) -> tuple[World, int]:
    """A 20 g target and one berry of ``layer`` on its truss -> (world, that berry's id)."""
    from strawpick.sim_eval import scenario as S

    target = S.Placement(0.0, 0.32, 0.36, peduncle=0.05)
    other = {
        "bottom": S.Placement(0.01, 0.32, 0.36 - 0.045, "unripe", 0.02, 0.005, peduncle=0.09),
        "central": S.Placement(0.036, 0.32, 0.36, peduncle=0.05),
        "top": S.Placement(0.03, 0.32, 0.38 + 0.015, "unripe", 0.02, 0.005, peduncle=0.015),
    }[layer]
    return World(S.custom([target, other])), 1


def coupling_figures() -> list[Figure]:
    """The target's displacement when a berry on its truss is held aside, by layer."""
    world, sib = _pair("central")
    scn = world.scenario
    node, anchor = np.array(scn.trusses[0].node), np.array(scn.trusses[0].anchor)
    body = world._body[sib]
    lever = float(np.linalg.norm(world.data.xipos[body] - node))
    stem = float(np.linalg.norm(node - anchor))
    estimate = 0.025 / (1 + 2 * lever / stem)
    moved = hold_aside(world, sib, np.array([0.025, 0.0, 0.0]), 0)
    out = [
        Figure(
            f"target moved by a sibling held 25 mm aside [mm] (limp: {estimate * 1000:.1f})",
            moved * 1000,
            "mm",
            0.8 * estimate * 1000,
            25.0,
            "between a limp truss (no bending stiffness: a node on a stem s pulled by the "
            "sibling's pedicel of lever p, 25 / (1 + 2 p / s), less 20%) and a rigid one (the "
            "target moves with the sibling); the paper's Fig. 10(a): the branch swings together",
        )
    ]
    for layer, offset in (
        ("bottom", (0.0, 0.0, 0.02)),
        ("bottom", (0.02, 0.0, 0.0)),
        ("central", (0.02, 0.0, 0.0)),
        ("top", (0.02, 0.0, 0.0)),
    ):
        world, other = _pair(layer)
        moved = hold_aside(world, other, np.array(offset), 0)
        how = "lifted" if offset[2] else "held aside"
        out.append(
            Figure(
                f"target moved, same-truss {layer} obstacle {how} 20 mm [mm]",
                moved * 1000,
                "mm",
                1.0,
                20.0,
                "issue 14 / the paper's Fig. 10(a): pushing a berry on the target's truss "
                "moves the target (more than 1 mm, less than the push)",
            )
        )
    return out


def settle_time(kind: str = "cluster", seed: int = 0, speed: float = 0.005) -> float:
    """Seconds [s] from the built scene until every berry moves slower than ``speed`` [m/s]."""
    from strawpick.sim_eval import scenario as S
    from strawpick.sim_eval.world import WorldConfig

    world = World(S.generate(kind, seed), WorldConfig(settle_s=0.0))
    last = 0.0
    while world.time < 5.0:
        world.step(5)
        if max(world.berry_speed(b) for b in world.berry_ids) >= speed:
            last = world.time
    return last


def real_time_factors(
    seconds: float = 0.04,
    repeats: int = 100,
    seed: int = 0,
    timer: Callable[[], float] = time.perf_counter,
) -> tuple[float, float]:
    """(bare mj_step, World with the arm and gripper controllers) real-time factors on a
    settled cluster scene, each the best of ``repeats`` interleaved runs of ``seconds``.

    Each repeat times bare ``mj_step`` on a copy of the world's state, then ``World.step`` with
    :class:`~strawpick.sim_eval.robot.SimArm` and :class:`~strawpick.sim_eval.robot.SimGripper`
    attached and the arm moving back and forth between two points under the target (the
    reference generator and the servo at work), for the same number of steps. On a shared host
    other processes only ever add time, so the shortest of many short interleaved runs is each
    loop's own cost (a run of 10 steps, under a millisecond, mostly runs uninterrupted) and the
    ratio of the two is the world's overhead; one long run of each measures the host's load as
    much as the code. ``timer`` [s] is injectable for tests.
    """
    import mujoco

    from strawpick.runtime.control.kinematics import inverse
    from strawpick.sim_eval import scenario as S
    from strawpick.sim_eval.robot import SimArm, SimGripper

    if repeats < 1 or seconds <= 0:
        raise ValueError(
            f"real_time_factors: need repeats >= 1 and seconds > 0, got {repeats}, {seconds}"
        )
    world = World(S.generate("cluster", seed))
    arm = SimArm(world)
    SimGripper(world)
    m, d = world.model, mujoco.MjData(world.model)
    n = max(1, int(seconds / m.opt.timestep))
    c = world.berry_box(world.scenario.target).center
    points = [c + [0.04, 0.0, -0.06], c + [-0.04, 0.0, -0.06]]
    bare, stepped, legs = [], [], 0
    for _ in range(repeats):
        mujoco.mj_copyData(d, m, world.data)
        t0 = timer()
        for _ in range(n):
            mujoco.mj_step(m, d)
        bare.append(timer() - t0)
        if not arm.is_moving():
            arm.move_joints(inverse(arm.cfg, points[legs % 2], near=arm.joints().q), 0.5)
            legs += 1
        t0 = timer()
        world.step(n)
        stepped.append(timer() - t0)
    return n * m.opt.timestep / min(bare), n * m.opt.timestep / min(stepped)


def speed_figure(bare: float, controlled: float) -> Figure:
    """The step-cost check: the world with its controllers against bare ``mj_step``."""
    return Figure(
        f"real-time factor, World.step with arm and gripper controllers / bare mj_step "
        f"(best of interleaved runs; bare {bare:.1f}x)",
        controlled / bare,
        "",
        0.75,
        1.5,
        "issue 14: the world with arm and gripper controllers stays within 25% of bare mj_step",
    )


def truss_kick(seconds: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sibling kicked at 0.1 m/s along x: (T,) times [s], (T,) its and (T,) the target's
    x displacement [m] (the plot of the report)."""
    world, sib = _pair("central")
    start = (world.berry_pose(sib)[0][0], world.berry_pose(0)[0][0])
    world.data.qvel[world._free_dof[sib]] += 0.1
    times, a, b = [], [], []
    for _ in range(int(round(seconds / world.timestep))):
        world.step()
        times.append(world.time)
        a.append(world.berry_pose(sib)[0][0] - start[0])
        b.append(world.berry_pose(0)[0][0] - start[1])
    return np.array(times), np.array(a), np.array(b)


@dataclass(frozen=True)
class DisturbanceResponse:
    """How far the target of one cluster scene moves under the suites' strongest gust and
    shake (docs/simulation.md, "Wind and shake"), beside the quasi-static reference."""

    seed: int
    gust_force: float  # [N] the gust's drag on the target
    gust_static: float  # [m] the target alone as a pendulum from its node, static deflection
    rest_peak: float  # [m] the same, undisturbed (what settling leaves)
    gust_peak: float  # [m] the target's largest horizontal displacement with the gust
    shake_peak: float  # [m] the target's largest displacement relative to the arm's base


def disturbance_response(
    seed: int,
    speed: float = 2.0,
    duration: float = 3.0,
    amplitude: float = 0.003,
    hz: float = 3.0,
    seconds: float = 4.0,
) -> DisturbanceResponse:
    """The target of the settled ``cluster`` scene ``seed``: a gust of ``speed`` [m/s] along x
    for ``duration`` [s] on every berry (each with its own drag,
    :func:`~strawpick.sim_eval.disturbance.drag_force`), and separately the platform shaking
    ``amplitude`` [m] at ``hz`` along x; each the largest horizontal displacement over
    ``seconds`` from where the target hung at time 0. The robot's base does not move, so the
    displacement in the world is the one relative to the arm. ``gust_static`` is the
    reference a reader can check by hand: the target and its pedicel as a rigid pendulum about
    its branch node (:func:`pedicel_pendulum`) deflects L F / (m g L + k) x L under a steady
    force F at its centre (small angles); the node itself also moves, because the gust blows on
    the whole truss."""
    from dataclasses import replace

    from strawpick.sim_eval import scenario as S
    from strawpick.sim_eval.disturbance import drag_force

    base = S.generate("cluster", seed)
    wind = []
    for b in base.berries:
        force = drag_force(speed, b.width, b.length)
        wind.append((0.2, b.id, (force, 0.0, 0.0), duration))
    gusty = replace(base, disturbances=replace(base.disturbances, wind=tuple(wind)))
    target = base.target

    def peak(scn: S.Scenario) -> tuple[World, float]:
        # the largest horizontal displacement of the target over ``seconds``
        world = World(scn)
        start = world.berry_pose(target)[0][:2].copy()
        most = 0.0
        for _ in range(int(round(seconds / world.timestep))):
            world.step()
            most = max(most, float(np.hypot(*(world.berry_pose(target)[0][:2] - start))))
        return world, most

    _, rest_peak = peak(base)
    _, gust_peak = peak(gusty)
    _, shake_peak = peak(S.with_shake(base, amplitude, hz))
    spec_t = next(b for b in base.berries if b.id == target)
    force = drag_force(speed, spec_t.width, spec_t.length)
    still = World(base)
    _, restoring, _ = pedicel_pendulum(still, target)
    jnt = still.model.joint(f"ped{target}_0").id
    lever = float(np.linalg.norm(still.data.xipos[still._body[target]] - still.data.xanchor[jnt]))
    static = force * lever * lever / restoring
    return DisturbanceResponse(seed, force, static, rest_peak, gust_peak, shake_peak)


DISTURBANCE_SEEDS = (0, 1, 2, 3)


def measure(quick: bool = False) -> list[Figure]:
    """Every figure of the report; ``quick`` measures two swing sizes and a shorter speed run."""
    from strawpick.sim_eval import scenario as S
    from strawpick.sim_eval.plant import DAMPING_RATIO
    from strawpick.sim_eval.world import WorldConfig

    sizes = SWING_SIZES[1:2] + SWING_SIZES[-1:] if quick else SWING_SIZES
    figures = swing_figures(sizes) + coupling_figures()
    times, _, target = truss_kick(5.0)
    late = times > 1.0  # the truss's own mode, once the kicked berry's swing has died out
    period, zeta = period_and_damping(times[late], target[late])
    figures.append(
        Figure(
            f"damping ratio of a kicked truss's swing (period {period:.3f} s)",
            zeta,
            "",
            DAMPING_RATIO[0],
            DAMPING_RATIO[1],
            "plant.DAMPING_RATIO (the stem's hinges take the mean of their berries' ratios)",
        )
    )
    world = World(S.custom([S.Placement(0.3, 0.33, 0.36)]), WorldConfig(settle_s=0.0))
    figures.append(
        Figure(
            "clear aperture of the open ring [mm]",
            clear_aperture(world) * 1000,
            "mm",
            34.5,
            35.5,
            "the paper, Section 3.1.2: the gripper fingers' 35 mm aperture",
        )
    )
    settle = settle_time()
    figures.append(
        Figure(
            "settle time of a cluster scene [s] (every berry under 5 mm/s)",
            settle,
            "s",
            0.0,
            WorldConfig().settle_s,
            "must end within WorldConfig.settle_s, the settling run before time 0",
        )
    )
    bare, controlled = real_time_factors(0.04, 60 if quick else 150)
    figures.append(speed_figure(bare, controlled))
    return figures


def markdown(
    figures: list[Figure],
    plot: str | None,
    responses: Sequence[DisturbanceResponse] = (),
) -> str:
    """The report: one table row per figure, the plot (or why there is none), and the
    disturbance responses (reported, no stated range: the field has no published figure)."""
    lines = [
        "# Simulated world: fidelity",
        "",
        "| figure | measured | range | pass | source |",
        "|---|---|---|---|---|",
    ]
    for f in figures:
        lines.append(
            f"| {f.name} | {f.value:.4g} | {f.lo:.4g} .. {f.hi:.4g} | "
            f"{'yes' if f.passed else '**no**'} | {f.source} |"
        )
    lines.append("")
    lines.append(
        f"![a kicked sibling and its target]({plot})"
        if plot
        else "No plot: matplotlib is not installed in this environment."
    )
    if responses:
        lines += [
            "",
            "## Disturbance response (reported, no stated range)",
            "",
            "The target of `cluster` scenes under a 2 m/s gust of 3 s along x on every berry, and "
            "with the platform shaking 3 mm at 3 Hz (the suites' strongest draws); the largest "
            "horizontal displacement over 4 s. *Static* is the target alone as a rigid pendulum "
            "about its branch node under the gust's steady drag: the node moves too, since the "
            "gust blows on the whole truss.",
            "",
            "| scene | drag on the target | static, berry alone | undisturbed | gust | shake |",
            "|---|---|---|---|---|---|",
        ]
        for r in responses:
            lines.append(
                f"| {r.seed} | {r.gust_force * 1e3:.2f} mN | {r.gust_static * 1e3:.2f} mm | "
                f"{r.rest_peak * 1e3:.2f} mm | {r.gust_peak * 1e3:.2f} mm | "
                f"{r.shake_peak * 1e3:.2f} mm |"
            )
    return "\n".join(lines) + "\n"


def write_report(out: str | Path, quick: bool = False) -> tuple[list[Figure], Path]:
    """Measure every figure and write ``out``/fidelity.md (and truss_kick.png with
    matplotlib) -> (figures, the report's path). The disturbance responses are measured
    unless ``quick``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures = measure(quick)
    responses = [] if quick else [disturbance_response(s) for s in DISTURBANCE_SEEDS]
    plot = None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        have_plot = True
    except ImportError:
        have_plot = False
    if have_plot:
        t, sib, target = truss_kick()
        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.plot(t, sib * 1000, label="kicked sibling (0.1 m/s)")
        ax.plot(t, target * 1000, label="target on the same truss")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("x displacement [mm]")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "truss_kick.png", dpi=100)
        plt.close(fig)
        plot = "truss_kick.png"
    path = out / "fidelity.md"
    path.write_text(markdown(figures, plot, responses))
    return figures, path

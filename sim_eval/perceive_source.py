"""The simulator as a camera for ``strawpick perceive --source sim [SCENARIO [SEED]]``.

A :class:`strawpick.runtime.hardware.CameraSource` that the CLI's source table
(:data:`strawpick.cli.CAMERA_SOURCES`) names, so the runtime's perceive command never imports
the simulator: a scenario (``cluster`` unless given) is generated with the seed (0 unless
given), and each grab advances the world by one frame period (1/30 s) before rendering.

``sim SCENARIO SEED 2`` (``strawpick perceive --source sim cluster 3 --second-source sim
cluster 3 2``) is the robot's second camera (:func:`strawpick.sim_eval.rig.second_camera`) in
the world the last ``sim SCENARIO SEED`` opened: it renders without advancing the world, so
both views show one instant (the perception loop grabs the first camera first). The world is
always built with the second camera, which changes neither its physics nor the first camera's
images.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strawpick.errors import UsageError
from strawpick.runtime.hardware import OpenedCamera
from strawpick.sim_eval.camera import SimCamera
from strawpick.sim_eval.rig import second_camera
from strawpick.sim_eval.scenario import generate
from strawpick.sim_eval.world import World, WorldConfig
from strawpick.types import RGBDFrame

#: the worlds opened in this process, by (scenario, seed): a second source renders in the first's
_OPENED: dict[tuple[str, int], World] = {}


class SteppedCamera:
    """The simulator's camera, advancing the world one frame period (1/30 s) per grab."""

    def __init__(self, camera: SimCamera, world: World, period: float = 1 / 30) -> None:
        self.camera, self.world, self.period = camera, world, period
        self.intrinsics = camera.intrinsics

    def grab(self) -> RGBDFrame:
        self.world.run(self.period)
        return self.camera.grab()

    def close(self) -> None:
        self.camera.close()


class SecondCamera:
    """The world's second camera, rendering the world as the first camera's grab left it."""

    def __init__(self, camera: SimCamera) -> None:
        self.camera = camera
        self.intrinsics = camera.intrinsics

    def grab(self) -> RGBDFrame:
        return self.camera.grab()

    def close(self) -> None:
        self.camera.close()


def open_sim_camera(args: Sequence[str]) -> OpenedCamera:
    """``[SCENARIO [SEED [CAMERA]]]`` -> a stepped simulated camera with its true extrinsic;
    CAMERA 2: the second camera of the world opened last for SCENARIO and SEED (module doc)."""
    scenario = args[0] if args else "cluster"
    seed = int(args[1]) if len(args) > 1 else 0
    which = args[2] if len(args) > 2 else "1"
    key = (scenario, seed)
    if which not in ("1", "2"):
        raise UsageError(f"--source sim {scenario} {seed} {which}: the camera is 1 or 2")
    if which == "2":
        if key not in _OPENED:
            raise UsageError(
                f"--source sim {scenario} {seed} 2: the second camera of a world not opened "
                f"(open 'sim {scenario} {seed}' first)"
            )
        world = _OPENED[key]
        camera = SimCamera(world, np.random.default_rng([seed, 1]), index=1)
        return OpenedCamera(SecondCamera(camera), camera.camera_to_arm)
    world = World(generate(scenario, seed), WorldConfig(extra_cameras=(second_camera(),)))
    _OPENED[key] = world
    camera = SimCamera(world, np.random.default_rng(seed))
    return OpenedCamera(SteppedCamera(camera, world), camera.camera_to_arm)

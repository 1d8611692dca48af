"""``strawpick calibrate``: the camera -> arm extrinsic from a ChArUco board on the gripper.

    strawpick calibrate board [--out board.png] [--dpi 300]          print this, 100% scale
    strawpick calibrate record DIR --robot MODULE:FUNC               move, grab, save
    strawpick calibrate solve DIR --mount-z M [--out camera_to_arm.yaml]
    strawpick calibrate --robot MODULE:FUNC --mount-z M [--dir DIR] [--out ...]

The last form records into DIR (default ``runs/calibration``) and solves at once. ``--robot``
names a function that returns the team's :class:`strawpick.runtime.hardware.Robot`
(``strawpick.sim_eval.calib_board:sim_robot`` for the simulator with a board on its gripper);
the arm moves from where it stands through ``--poses`` poses in a box of ``--spread`` metres,
behind a :class:`~strawpick.runtime.safety.GuardedArm` with the ``--config`` arm's limits.
The Robot's own ``camera_to_arm``, unless it is the identity, is kept in the recording as
``reference.yaml`` (the simulator's truth, or the calibration the robot ran with) and the
solved one is compared with it. See docs/calibration.md.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import numpy as np
import yaml

from strawpick.cli import Command
from strawpick.config import ConfigError
from strawpick.errors import InvalidInputError
from strawpick.options import add_options, values_of
from strawpick.runtime.charuco import BoardConfig, board_image, write_png_with_dpi
from strawpick.runtime.control.kinematics import ScaraConfig
from strawpick.runtime.handeye import (
    HandEyeResult,
    calibration_poses,
    record,
    rotation_angle_deg,
    solve_recording,
    wait_at_rest,
    write_calibration,
)
from strawpick.runtime.hardware import Robot
from strawpick.runtime.picking_config import load_picking_config
from strawpick.runtime.safety import guarded_robot

REFERENCE_FILE = "reference.yaml"  # the Robot's own camera_to_arm at record time
#: the BoardConfig fields given one option each (``--squares X Y`` sets the other two)
BOARD_OPTIONS = ("square_length", "marker_length", "dictionary")
BOARD_FLAGS = {"square_length": "--square", "marker_length": "--marker"}


def _board_args(parser: argparse.ArgumentParser) -> None:
    d = BoardConfig()
    parser.add_argument(
        "--squares",
        type=int,
        nargs=2,
        default=(d.squares_x, d.squares_y),
        metavar=("X", "Y"),
        help="squares across and down (default %(default)s)",
    )
    add_options(parser, BoardConfig, BOARD_OPTIONS, flags=BOARD_FLAGS)


def _board(args: argparse.Namespace) -> BoardConfig:
    squares_x, squares_y = args.squares
    return BoardConfig(squares_x, squares_y, **values_of(args, BOARD_OPTIONS))


def _record_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", required=True, help="MODULE:FUNC returning a strawpick Robot")
    parser.add_argument("--poses", type=int, default=12, help="views to record (default 12)")
    parser.add_argument(
        "--spread",
        type=float,
        nargs=3,
        default=(0.08, 0.06, 0.08),
        metavar=("DX", "DY", "DZ"),
        help="box of tip positions around the start, metres (default %(default)s)",
    )
    parser.add_argument(
        "--speed", type=float, default=0.3, help="fraction of the joint speed limits (default 0.3)"
    )
    parser.add_argument(
        "--settle", type=float, default=0.5, help="seconds at rest before each image (default 0.5)"
    )
    parser.add_argument("--config", help="runtime YAML whose scara: block has the arm's links")
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the random poses",
    )
    _board_args(parser)


def _solve_args(parser: argparse.ArgumentParser, required: bool = True) -> None:
    parser.add_argument(
        "--mount-z",
        type=float,
        required=required,
        help="height of the board's centre above the gripper tip, metres "
        "(negative below it; the simulator's board: -0.03)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("camera_to_arm.yaml"),
        help="calibration file to write (default %(default)s)",
    )
    parser.add_argument(
        "--max-rms",
        type=float,
        default=1.5,
        help="refuse a result whose reprojection RMS exceeds this, px (default %(default)s)",
    )


def _open_robot(spec: str) -> Robot:
    """The Robot that the ``--robot MODULE:FUNC`` factory returns."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ConfigError(f"--robot {spec!r}: expected MODULE:FUNC")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"--robot {spec!r}: no module {exc.name!r}") from None
    except AttributeError as exc:
        raise ConfigError(f"--robot {spec!r}: {exc}") from None
    robot = factory()
    if not isinstance(robot, Robot):
        raise ConfigError(f"--robot {spec!r} returned {type(robot).__name__}, not a Robot")
    return robot


def _record(args: argparse.Namespace, folder: Path) -> Path:
    board = _board(args)
    scara = load_picking_config(args.config).scara if args.config else ScaraConfig()
    robot = guarded_robot(_open_robot(args.robot), scara)  # every command checked, as in a pick
    try:
        start = robot.arm.joints().q
        poses = calibration_poses(scara, start, args.poses, tuple(args.spread), args.seed)
        path = record(
            robot.arm,
            robot.camera,
            robot.clock,
            folder,
            poses,
            board,
            scara,
            settle_s=args.settle,
            speed_scale=args.speed,
        )
        robot.arm.move_joints(start, args.speed)
        wait_at_rest(robot.arm, robot.clock)
    finally:
        robot.camera.close()
    reference = np.asarray(robot.camera_to_arm, dtype=np.float64)
    if not np.allclose(reference, np.eye(4)):
        data = {"camera_to_arm": reference.tolist()}
        (folder / REFERENCE_FILE).write_text(yaml.safe_dump(data, sort_keys=False))
    print(f"recorded {len(poses)} views in {folder} ({path.name})")
    return path


def _report(result: HandEyeResult, folder: Path) -> None:
    s = result.summary()
    print(
        f"views: {s['views_used']} used, {len(s['views_without_board'])} without the board\n"
        f"reprojection: RMS {s['reprojection_rms_px']:.3f} px, worst view "
        f"{s['reprojection_max_view_px']:.3f} px\n"
        f"board pose against PnP: RMS {s['board_pose_rms_mm']:.2f} mm, "
        f"{s['board_pose_rms_deg']:.3f} deg"
    )
    t = result.camera_to_arm[:3, 3]
    print(f"camera in the arm frame: x {t[0]:.4f} y {t[1]:.4f} z {t[2]:.4f} m")
    reference_file = folder / REFERENCE_FILE
    if reference_file.exists():
        ref = np.array(yaml.safe_load(reference_file.read_text())["camera_to_arm"])
        mm = 1000 * float(np.linalg.norm(result.camera_to_arm[:3, 3] - ref[:3, 3]))
        deg = rotation_angle_deg(result.camera_to_arm[:3, :3].T @ ref[:3, :3])
        print(
            f"against the robot's own camera_to_arm ({REFERENCE_FILE}): {mm:.2f} mm, {deg:.3f} deg"
        )


def _solve(args: argparse.Namespace, folder: Path) -> int:
    result = solve_recording(folder, args.mount_z)
    _report(result, folder)
    if not result.rms_px <= args.max_rms:
        raise InvalidInputError(
            f"reprojection RMS {result.rms_px:.3f} px is above --max-rms {args.max_rms}; "
            f"{args.out} not written (see docs/calibration.md)",
            path=folder,
        )
    write_calibration(result, args.out, source=str(folder))
    print(f"wrote {args.out}")
    return 0


def _configure_board(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("calibration_board.png"))
    parser.add_argument("--dpi", type=float, default=300.0)
    parser.add_argument("--margin", type=float, default=0.01, help="white border, metres")
    _board_args(parser)


def _run_board(args: argparse.Namespace) -> int:
    board = _board(args)
    path = write_png_with_dpi(board_image(board, args.dpi, args.margin), args.out, args.dpi)
    width, height = board.size
    print(
        f"wrote {path}: {board.squares_x} x {board.squares_y} squares of "
        f"{board.square_length * 1000:g} mm, markers {board.marker_length * 1000:g} mm "
        f"({board.dictionary}); pattern {width * 1000:g} x {height * 1000:g} mm. Print at "
        f"100% ({args.dpi:g} dpi) and check one square with a ruler."
    )
    return 0


def _configure_record(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path, help="recording folder to create")
    _record_args(parser)


def _run_record(args: argparse.Namespace) -> int:
    _record(args, args.dir)
    return 0


def _configure_solve(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path, help="recording folder (from calibrate record)")
    _solve_args(parser)


def _run_solve(args: argparse.Namespace) -> int:
    return _solve(args, args.dir)


def _configure_all(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dir",
        type=Path,
        default=Path("runs/calibration"),
        help="recording folder to create (default %(default)s)",
    )
    _record_args(parser)
    _solve_args(parser)


def _run_all(args: argparse.Namespace) -> int:
    _record(args, args.dir)
    return _solve(args, args.dir)


BOARD = Command(configure=_configure_board, run=_run_board)
RECORD = Command(configure=_configure_record, run=_run_record)
SOLVE = Command(configure=_configure_solve, run=_run_solve)
CALIBRATE = Command(configure=_configure_all, run=_run_all)

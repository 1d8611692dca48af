"""Recorded sessions: the folder format round trip and a replay to identical snapshots."""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

from strawpick.runtime.camera_recording import (
    EndOfRecording,
    RecordingCamera,
    RecordingError,
    RecordingTap,
    SessionRecorder,
    depth_from_mm,
    depth_to_mm,
)
from strawpick.runtime.hardware import Camera
from strawpick.runtime.perception import PerceptionConfig, PerceptionLoop
from strawpick.runtime.tracking.tracker import TrackerConfig

_spec = importlib.util.spec_from_file_location(
    "synthetic_scenes", pathlib.Path(__file__).with_name("synthetic_scenes.py")
)
scenes = sys.modules.setdefault("synthetic_scenes", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(scenes)
Sphere = scenes.Sphere


def _frames(n):
    return [
        [
            Sphere((0.001 * t, 0.02, 0.40), 0.016, scenes.RED),
            Sphere((-0.07, 0.01 * np.sin(t), 0.45), 0.015, scenes.RED),
            Sphere((0.06, -0.04, 0.42 - 0.002 * t), 0.012, scenes.GREEN),
        ]
        for t in range(n)
    ]


def _strip(snapshot):
    """A snapshot without its latencies (which are wall-clock times)."""
    return (
        snapshot.timestamp,
        snapshot.berries,
        snapshot.target,
        snapshot.target_stale,
        snapshot.obstacles,
    )


def _run(camera, n, target=None):
    loop = PerceptionLoop(
        camera, scenes.BlobDetector(), np.eye(4), PerceptionConfig(tracker=TrackerConfig(n_init=2))
    )
    out = []
    for i in range(n):
        if i == 3:
            loop.set_target(target)
        out.append(loop.snapshot())
    return out


def _equal(a, b):
    return repr(_strip(a)) == repr(_strip(b))


def test_depth_mm_round_trip():
    d = np.array([[0.0, 0.4004, np.nan], [70.0, 1.2345, -1.0]])
    mm = depth_to_mm(d)
    assert mm.dtype == np.uint16 and mm.tolist() == [[0, 400, 0], [0, 1234, 0]]
    np.testing.assert_array_equal(depth_to_mm(depth_from_mm(mm)), mm)


def test_recording_replays_to_identical_snapshots(tmp_path):
    live_camera = scenes.SceneCamera(_frames(6))
    with SessionRecorder(tmp_path / "session", live_camera.intrinsics) as recorder:
        live = _run(RecordingTap(live_camera, recorder), 6, target=1)
    replay_camera = RecordingCamera(tmp_path / "session")
    assert isinstance(replay_camera, Camera) and len(replay_camera) == 6
    replayed = _run(replay_camera, 6, target=1)
    assert all(_equal(a, b) for a, b in zip(live, replayed, strict=True))
    assert live[-1].target is not None and live[-1].target.track_id == 1
    with pytest.raises(EndOfRecording):
        replay_camera.grab()


def test_frames_round_trip_exactly(tmp_path):
    camera = scenes.SceneCamera(_frames(2))
    frames = [camera.grab(), camera.grab()]
    with SessionRecorder(tmp_path, camera.intrinsics) as recorder:
        for f in frames:
            recorder.write(f)
    replay = RecordingCamera(tmp_path, loop=True)
    for f in frames + frames:  # loop=True starts over
        g = replay.grab()
        np.testing.assert_array_equal(f.color, g.color)
        np.testing.assert_array_equal(f.depth, g.depth)
        assert (f.timestamp, f.intrinsics) == (g.timestamp, g.intrinsics)


def test_broken_recordings_name_the_file(tmp_path):
    with pytest.raises(RecordingError, match="intrinsics.json"):
        RecordingCamera(tmp_path)
    camera = scenes.SceneCamera(_frames(1))
    with SessionRecorder(tmp_path, camera.intrinsics) as recorder:
        recorder.write(camera.grab())
    (tmp_path / "timestamps.csv").write_text("frame,timestamp_s\n0,0.0\n5,0.1\n")
    with pytest.raises(RecordingError, match=r"timestamps.csv:3"):
        RecordingCamera(tmp_path)
    (tmp_path / "timestamps.csv").write_text("frame,timestamp_s\n0,0.0\n1,0.1\n")
    replay = RecordingCamera(tmp_path)
    replay.grab()
    with pytest.raises(RecordingError, match="000001.png"):
        replay.grab()

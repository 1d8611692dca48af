"""The RealSense camera against a stand-in pyrealsense2 (no device here): imported only when
opened, aligned colour + depth, mm depth, pixel-centre intrinsics, newest-frame queue."""

import sys
import types

import numpy as np
import pytest

from strawpick.runtime.camera_realsense import RealSenseCamera
from strawpick.runtime.hardware import Camera


def fake_realsense(calls):
    rs = types.ModuleType("pyrealsense2")
    rs.stream = types.SimpleNamespace(color="color", depth="depth")
    rs.format = types.SimpleNamespace(rgb8="rgb8", z16="z16")
    color = np.full((480, 640, 3), 7, np.uint8)
    depth = np.full((480, 640), 400, np.uint16)

    class Frame:
        def __init__(self, data):
            self.data = data

        def get_data(self):
            return self.data

    class Frameset:
        def as_frameset(self):
            return self

        def get_timestamp(self):
            return 1500.0  # ms

        def get_color_frame(self):
            return Frame(color)

        def get_depth_frame(self):
            return Frame(depth)

    intr = types.SimpleNamespace(width=640, height=480, fx=615.0, fy=616.0, ppx=319.5, ppy=239.5)
    profile = types.SimpleNamespace(
        get_device=lambda: types.SimpleNamespace(
            first_depth_sensor=lambda: types.SimpleNamespace(get_depth_scale=lambda: 0.001)
        ),
        get_stream=lambda s: types.SimpleNamespace(
            as_video_stream_profile=lambda: types.SimpleNamespace(get_intrinsics=lambda: intr)
        ),
    )

    class Pipeline:
        def start(self, config, queue):
            calls.append(("start", config.streams, queue.capacity))
            return profile

        def stop(self):
            calls.append(("stop",))

    class Config:
        def __init__(self):
            self.streams = []

        def enable_stream(self, *args):
            self.streams.append(args)

        def enable_device(self, serial):
            self.streams.append(("device", serial))

    class Queue:
        def __init__(self, capacity):
            self.capacity = capacity

        def wait_for_frame(self, timeout_ms):
            calls.append(("wait", timeout_ms))
            return Frameset()

    rs.pipeline, rs.config, rs.frame_queue = Pipeline, Config, Queue
    rs.align = lambda to: types.SimpleNamespace(process=lambda frames: frames)
    return rs


def test_camera_with_a_stand_in_device(monkeypatch):
    calls = []
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake_realsense(calls))
    camera = RealSenseCamera()
    assert isinstance(camera, Camera)
    assert calls[0] == (
        "start",
        [("color", 640, 480, "rgb8", 30), ("depth", 640, 480, "z16", 30)],
        1,  # only the newest frameset is kept
    )
    assert (camera.intrinsics.cx, camera.intrinsics.cy) == (320.0, 240.0)
    frame = camera.grab()
    assert frame.timestamp == 1.5 and frame.depth.dtype == np.float32
    assert frame.depth[0, 0] == np.float32(400) * np.float32(0.001)
    camera.close()
    assert calls[-1] == ("stop",)


def test_missing_pyrealsense2_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(RuntimeError, match=r"strawpick\[realsense\]"):
        RealSenseCamera()

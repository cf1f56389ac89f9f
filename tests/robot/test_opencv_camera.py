"""OpencvCamera on a video file (no camera in CI) and on a device that does not exist."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hal.errors import DeviceNotConnectedError, DeviceTimeoutError
from hal.opencv_camera import OpencvCamera, OpencvCameraConfig


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    assert writer.isOpened()
    for i in range(5):
        bgr = np.zeros((48, 64, 3), np.uint8)
        bgr[:, :, 2] = 200  # red in BGR
        bgr[:, :8 * (i + 1), 1] = 200
        writer.write(bgr)
    writer.release()
    return path


def test_reads_rgb_frames_resized_with_increasing_seq(video):
    cam = OpencvCamera(OpencvCameraConfig(device=str(video), width=32, height=24, fourcc=""))
    with cam:
        frames = [cam.read() for _ in range(3)]
        assert [f.seq for f in frames] == [0, 1, 2]
        f = frames[0]
        assert f.image.shape == (24, 32, 3) and f.image.dtype == np.uint8
        assert f.image[..., 0].mean() > 150 and f.image[..., 2].mean() < 60  # RGB order
        assert frames[1].stamp_ns >= frames[0].stamp_ns
        with pytest.raises(DeviceTimeoutError, match="no frame"):
            for _ in range(10):
                cam.read()


def test_missing_device_is_a_clear_error():
    cam = OpencvCamera(OpencvCameraConfig(device="/dev/video97"))
    with pytest.raises(DeviceNotConnectedError, match="/dev/video97.*cannot be opened"):
        cam.configure()


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="fourcc"):
        OpencvCameraConfig(fourcc="MJPEG")
    with pytest.raises(ValueError, match="fps"):
        OpencvCameraConfig(fps=-1.0)

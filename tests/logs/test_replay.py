"""The replay camera (camera = "replay") and ``soccerbot logs``."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from hal import create
from hal.config import config_from_mapping
from hal.errors import ConfigError, DeviceNotConnectedError, HalError
from hal.replay_camera import ReplayCamera, ReplayCameraConfig, ReplayFinishedError
from logs.recorder import Recorder, RecorderConfig
from robot.commands import logs as logs_cmd
from robot.commands import replay as replay_cmd
from tests.logs.conftest import ROOMY, field_image

T0, DT = 5_000_000_000, 40_000_000


@pytest.fixture(scope="module")
def png_file(tmp_path_factory):
    """6 lossless frames 40 ms apart, with features computed by real perception."""
    from perception import extract_features

    path = tmp_path_factory.mktemp("replay") / "frames.mcap"
    with Recorder(path, RecorderConfig(image_format="png", **ROOMY)) as rec:
        for k in range(6):
            img = np.ascontiguousarray(np.broadcast_to(field_image(48, 64, k), (48, 64, 3)))
            rec.write_image("/camera/image", img, T0 + k * DT, seq=100 + k)
            rec.write("/perception/features", extract_features(img), T0 + k * DT)
    return path


class _FakeTime:
    def __init__(self):
        self.now = 0
        self.sleeps: list[float] = []

    def clock(self) -> int:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += int(s * 1e9)


def test_replay_camera_plays_frames_at_recorded_times(png_file):
    fake = _FakeTime()
    cam = ReplayCamera(ReplayCameraConfig(path=str(png_file)), fake.clock, fake.sleep)
    with cam:
        frames = [cam.read() for _ in range(6)]
        with pytest.raises(ReplayFinishedError, match="loop = true"):
            cam.read()
    assert [f.seq for f in frames] == list(range(100, 106))
    assert [f.stamp_ns for f in frames] == [T0 + k * DT for k in range(6)]
    assert np.array_equal(frames[2].image, field_image(48, 64, 2))
    assert fake.sleeps == pytest.approx([DT / 1e9] * 5)
    assert cam.state == "closed"


def test_replay_camera_as_fast_as_possible_never_sleeps_and_loops(png_file):
    fake = _FakeTime()
    cfg = config_from_mapping(ReplayCameraConfig, {"path": str(png_file), "realtime": False,
                                                   "loop": True}, where="[camera]")
    with ReplayCamera(cfg, fake.clock, fake.sleep) as cam:
        seqs = [cam.read().seq for _ in range(8)]
    assert seqs == [100, 101, 102, 103, 104, 105, 100, 101] and fake.sleeps == []


def test_replay_camera_from_registry_and_bad_config(png_file, tmp_path):
    cam = create("camera", "replay", ReplayCameraConfig(path=str(png_file), realtime=False,
                                                        start_ns=T0 + 3 * DT))
    with cam:
        assert cam.read().seq == 103
    with pytest.raises(DeviceNotConnectedError, match="does not exist"):
        ReplayCamera(ReplayCameraConfig(path=str(tmp_path / "none.mcap"))).configure()
    with pytest.raises(HalError, match="needs a file"):
        ReplayCamera().configure()
    (tmp_path / "junk.mcap").write_bytes(b"not a log")
    with pytest.raises(HalError, match="not an MCAP file"):
        ReplayCamera(ReplayCameraConfig(path=str(tmp_path / "junk.mcap"))).configure()
    with pytest.raises(ConfigError, match="speed"):
        config_from_mapping(ReplayCameraConfig, {"speed": 0.0})


def _cli(module, argv):
    parser = argparse.ArgumentParser()
    module.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_logs_info_shows_topics_counts_and_duration(sample_file, capsys):
    assert _cli(logs_cmd, ["logs", "info", str(sample_file)]) == 0
    out = capsys.readouterr().out
    assert "/camera/image" in out and "/can/frames" in out and "zstd" in out
    assert "duration:    0.647 s" in out  # 19 frames x 33 ms + 2 CAN frames x 10 ms


def test_logs_recover_cli_and_clear_errors(sample_file, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    data = sample_file.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert _cli(logs_cmd, ["logs", "info", str(cut)]) == 2
    assert "logs recover" in capsys.readouterr().err
    assert _cli(logs_cmd, ["logs", "recover", str(cut), str(tmp_path / "ok.mcap")]) == 0
    assert "cut short; kept" in capsys.readouterr().out
    assert _cli(logs_cmd, ["logs", "info", str(tmp_path / "ok.mcap")]) == 0
    assert _cli(logs_cmd, ["logs", "recover", str(cut), str(cut)]) == 2
    assert _cli(replay_cmd, ["replay", str(cut)]) == 2

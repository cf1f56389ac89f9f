"""Config loading and ``soccerbot run`` bad input: one-line errors, exit code 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from hal.errors import ConfigError
from robot.cli import main
from robot.config import config_from_dict, load_config
from tests.robot.run_child import FAKE_WALL

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

FAKE = FAKE_WALL.replace("floor_s = 0", "floor_s = 0\nduration_s = 0.3")


def write(tmp_path, text: str) -> str:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("name", ["sim.toml", "robot.toml"])
def test_shipped_configs_load(name):
    cfg = load_config(CONFIGS / name)
    assert cfg.loop.rate_hz == 30.0


def test_robot_config_is_can0_opencv_wall_clock_with_signing():
    cfg = load_config(CONFIGS / "robot.toml")
    assert (cfg.drive.backend, cfg.drive.config.interface, cfg.drive.config.channel) == (
        "can", "socketcan", "can0")
    assert (cfg.camera.backend, cfg.camera.config.device) == ("opencv", "/dev/video0")
    assert cfg.run.clock == "wall" and cfg.sim is None
    assert cfg.telemetry.enabled and cfg.telemetry.key_file and cfg.safety.require_gcs
    assert not cfg.safety.auto_arm


@pytest.mark.parametrize("text, key", [
    ("[loop]\nrate_hz = 30.0\nspeed = 3\n", "loop.speed"),
    ("[safety]\nframe_timeout_s = -1.0\n", "frame_timeout_s"),
    ("[loop]\nrate_hz = 5000.0\n", "rate_hz"),
    ("[loop]\nrate_hz = \"fast\"\n", "loop.rate_hz"),
    ("[drive]\nbackend = \"fake\"\nmax_speed_mps = 0.0\n", "max_speed_mps"),
    ("[drive]\nbackend = \"warp\"\n", "backend"),
    ("[camera]\nbackend = \"opencv\"\nfps = 0.0\n", "fps"),
    ("[wheels]\nn = 4\n", "[wheels]"),
    ("[telemetry]\nenabled = true\nkey_file = \"\"\n", "key_file"),
    ("[controller]\nkind = \"learned\"\n", "policy"),
])
def test_bad_config_names_the_key(text, key):
    import tomllib

    base = {"drive": {"backend": "fake"}, "camera": {"backend": "fake"},
            "run": {"clock": "wall"}}
    base.update(tomllib.loads(text))
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        config_from_dict(base)


def one_line_error(capfd, code: int, *needles: str) -> str:
    out, err = capfd.readouterr()
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2, (out, err)
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def test_cli_unknown_key_is_one_line_exit_2(tmp_path, capfd):
    path = write(tmp_path, FAKE + "[sim]\nkeeper_speed = 0.5\nbogus = 1\n")
    one_line_error(capfd, main(["run", "--config", path]), "sim.bogus", "valid keys")


def test_cli_out_of_range_value_is_one_line_exit_2(tmp_path, capfd):
    path = write(tmp_path, FAKE.replace("duration_s = 0.3", "duration_s = -2.0"))
    one_line_error(capfd, main(["run", "--config", path]), "duration_s")


def test_cli_missing_config_file(tmp_path, capfd):
    one_line_error(capfd, main(["run", "--config", str(tmp_path / "none.toml")]),
                   "does not exist")


def test_cli_missing_model_file_is_one_line_exit_2(tmp_path, capfd):
    path = write(tmp_path, FAKE)
    code = main(["run", "--config", path, "--controller", str(tmp_path / "policy.npz")])
    one_line_error(capfd, code, "policy.npz", "does not exist", "--controller scripted")


def test_cli_camera_that_cannot_be_opened_is_one_line_exit_2(tmp_path, capfd):
    path = write(tmp_path, FAKE.replace('backend = "fake"\npaced = true',
                                        'backend = "opencv"\ndevice = "/dev/video97"'))
    one_line_error(capfd, main(["run", "--config", path]), "/dev/video97", "cannot be opened")


def test_cli_can_interface_that_does_not_exist_is_one_line_exit_2(tmp_path, capfd):
    text = FAKE.replace('[drive]\nbackend = "fake"',
                        '[drive]\nbackend = "can"\ninterface = "socketcan"\n'
                        'channel = "nosuchcan0"\nconfigure_timeout_s = 0.2')
    one_line_error(capfd, main(["run", "--config", write(tmp_path, text)]), "nosuchcan0")


def test_cli_fake_devices_on_wall_clock_run_and_exit_0(tmp_path, capfd):
    code = main(["run", "--config", write(tmp_path, FAKE), "--record",
                 str(tmp_path / "r.mcap")])
    out, err = capfd.readouterr()
    assert code == 0, err
    assert "motors stopped" in out and "compute per cycle" in out
    assert (tmp_path / "r.mcap").stat().st_size > 0


def test_a_policy_in_a_world_it_was_not_trained_for_is_a_config_error(tmp_path):
    import tomllib

    from learning.train import TrainConfig, build_model, train
    from robot.assemble import build_controller

    models, quantiser = build_model(seed=0, n_trials=96, steps=150, pocket=True)
    res = train(models, quantiser, TrainConfig(trials=50, batch=50, max_speed=0.0,
                                               lem_levels=(0.0,), pocket=True, keeper="guard"),
                eval_trials=0)
    policy = res.policy.save(tmp_path / "policy.npz")
    data = tomllib.loads((CONFIGS / "sim.toml").read_text())
    data["controller"] = {"kind": "learned", "policy": str(policy)}
    data["sim"] = dict(data.get("sim", {}), learner_pocket=False, keeper_rule="guard")
    with pytest.raises(ConfigError, match="with the ball pocket.*set learner_pocket = true"):
        build_controller(config_from_dict(data, base_dir=CONFIGS))
    data["sim"] = dict(data["sim"], learner_pocket=True, keeper_rule="box")
    with pytest.raises(ConfigError, match="'guard' keeper.*set keeper_rule = 'guard'"):
        build_controller(config_from_dict(data, base_dir=CONFIGS))
    data["sim"]["keeper_rule"] = "guard"
    assert build_controller(config_from_dict(data, base_dir=CONFIGS)).policy.meta["pocket"]

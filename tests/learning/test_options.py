"""The shared command-line options of soccerbot train and bench_learning."""

import argparse

import pytest

from learning.options import add_setup_options, config_kwargs, identify_kwargs
from learning.train import TrainConfig


def _parse(*argv):
    p = argparse.ArgumentParser()
    add_setup_options(p)
    return p.parse_args(list(argv))


def test_defaults_are_the_paper_faithful_set_up():
    args = _parse()
    assert identify_kwargs(args) == {"starts": "full", "thresholds": "tercile", "pocket": False}
    cfg = TrainConfig(**config_kwargs(args))
    assert cfg == TrainConfig()


def test_departures_reach_the_config():
    args = _parse("--pocket", "--hold-on", "ball=1,goal=2", "--lem-levels", "0,0.5,1",
                  "--lem-max-trials", "500", "--alpha", "0.15", "--alpha-end", "0")
    cfg = TrainConfig(**config_kwargs(args))
    assert (cfg.pocket, cfg.hold_on, cfg.lem_levels, cfg.lem_max_trials, cfg.alpha,
            cfg.alpha_end) == (True, {"ball": 1, "goal": 2}, (0.0, 0.5, 1.0), 500, 0.15, 0.0)


def test_identify_trials_reach_build_model_only_when_given():
    assert "n_trials" not in identify_kwargs(_parse())
    assert identify_kwargs(_parse("--identify-trials", "2000"))["n_trials"] == 2000


def test_bad_levels_say_what_to_write():
    with pytest.raises(ValueError, match="comma-separated numbers like '0,0.5,1'"):
        config_kwargs(_parse("--lem-levels", "0;1"))


def test_the_best_set_up_file_parses_on_both_command_lines():
    """configs/best-setup.args (argparse @file) gives soccerbot train and bench_learning the
    set-up of learning/EXPERIMENTS.md section 10.8."""
    from pathlib import Path

    from robot.cli import build_parser

    preset = Path(__file__).resolve().parents[2] / "configs" / "best-setup.args"
    args = build_parser().parse_args(["train", f"@{preset}", "--model", "m", "--out", "r"])
    assert identify_kwargs(args) == {"starts": "mixed", "thresholds": "kmeans",
                                     "pocket": True, "n_trials": 2000}
    cfg = TrainConfig(dim=args.dim, **config_kwargs(args))
    assert (cfg.dim, cfg.pocket, cfg.hold_on, cfg.lem_max_trials, cfg.alpha, cfg.alpha_end) == (
        1, True, {"ball": 1, "goal": 2, "keeper": 1}, 1000, 0.15, 0.0)
    assert cfg.lem_levels == tuple(round(0.1 * i, 1) for i in range(11))

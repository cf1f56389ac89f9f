"""Learner set-ups (configs/profiles/*.toml): parsed strictly, and applied the same way by
every command that reads them."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import pytest

from learning.options import add_profile_options, profile_from_args
from learning.profile import Profile, ProfileError, names
from learning.reproduce.adapter import _profile
from learning.reproduce.plan import VARIANTS, make_plan
from robot.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]


def _bench_parser() -> argparse.ArgumentParser:
    spec = importlib.util.spec_from_file_location("bench_learning",
                                                  ROOT / "benchmarks" / "bench_learning.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.build_parser()


def test_the_shipped_profiles_parse():
    assert {"best", "paper"} <= set(names())
    best, paper = Profile.load("best"), Profile.load("paper")
    assert best.world.pocket and best.learner.hold_on == {"ball": 1, "goal": 2, "keeper": 1}
    assert not paper.world.pocket and paper.learner.hold_on is None
    assert paper.learner.alpha_end is None and paper.identify.thresholds == "tercile"
    for p in (best, paper):
        assert p.schedule.trials == 80_000 and p.train_config(0).profile == p.name


@pytest.mark.parametrize("argv", [[], ["--alpha", "0.1", "--patience", "9000", "--keeper", "box",
                                       "--hold-on", "none", "--no-pocket"]])
def test_every_command_applies_a_profile_identically(argv):
    """train, demo, reproduce (through its run specs and the adapter) and bench_learning turn
    the same --profile and options into the same run and the same identification."""
    base = ["--profile", "best", *argv]
    cli = build_parser()
    train = profile_from_args(cli.parse_args(["train", "--model", "m", "--out", "r", *base]))
    demo = profile_from_args(cli.parse_args(["demo", *base]))
    repro = profile_from_args(cli.parse_args(["reproduce", *base]))
    bench = profile_from_args(_bench_parser().parse_args(base))
    assert train == demo == repro == bench
    want = train.train_config(3)
    assert bench.train_config(3) == want
    spec = next(s for s in make_plan(repro, 5).runs() if s.variant == "proposed" and s.seed == 3)
    via_sweep = _profile(spec.profile).train_config(3, trials=spec.trials, **spec.settings)
    assert via_sweep == want
    assert _profile(spec.profile).identify_kwargs() == train.identify_kwargs()
    if argv:
        assert (want.alpha, want.scheduler["patience"], want.keeper, want.hold_on,
                want.pocket) == (0.1, 9000, "box", None, False)


def test_variants_only_change_what_they_name():
    prof = Profile.load("best")
    base = prof.train_config(0)
    for v, over in VARIANTS.items():
        cfg = prof.train_config(0, **over)
        changed = {k for k in over if getattr(cfg, k) != getattr(base, k)}
        assert changed <= set(over), v
        assert (cfg.alpha, cfg.hold_on, cfg.pocket, cfg.keeper) == (
            base.alpha, base.hold_on, base.pocket, base.keeper)
    assert prof.train_config(0, mode="fixed").scheduler["criterion"] == 0.8
    assert prof.train_config(0).scheduler["criterion"] == 0.5


def test_criterion_option_sets_the_runs_mode():
    p = argparse.ArgumentParser()
    add_profile_options(p)
    prof = profile_from_args(p.parse_args(["--mode", "fixed", "--criterion", "0.6"]))
    assert prof.train_config(0).scheduler["criterion"] == 0.6
    assert prof.schedule.criterion_proposed == 0.5


@pytest.mark.parametrize("text, msg", [
    ("[learner]\nalpah = 0.1\n", r"\[learner\]: unknown key\(s\) \['alpah'\]"),
    ("[world]\nkeeper = 'wall'\n", r"\[world\]: keeper must be one of"),
    ("[schedule]\npatience = 0\n", r"\[schedule\]: patience must be an integer >= 1"),
    ("[learner]\nalpha_restart = true\n", "need alpha_end"),
    ("[extra]\nx = 1\n", r"unknown key\(s\) \['extra'\]"),
    ("[learner\n", "not valid TOML"),
])
def test_a_bad_profile_names_the_file_section_and_key(tmp_path, text, msg):
    f = tmp_path / "mine.toml"
    f.write_text(text)
    with pytest.raises(ProfileError, match=msg) as err:
        Profile.load(f)
    assert str(f) in str(err.value)


def test_an_unknown_profile_lists_the_shipped_ones():
    with pytest.raises(ProfileError, match=r"no profile 'fastest'.*\['best', 'paper'"):
        Profile.load("fastest")


def test_overrides_are_checked_like_the_file():
    with pytest.raises(ProfileError, match="alpha must be in"):
        Profile.load("best").replace({"learner.alpha": 2.0})
    with pytest.raises(ProfileError, match="unknown setting 'learner.alfa'"):
        Profile.load("best").replace({"learner.alfa": 0.1})

"""Command-line options for a learner set-up, shared by every command that trains or
evaluates (``soccerbot train``, ``reproduce``, ``evaluate``, ``demo``,
``benchmarks/bench_learning.py``).

``add_profile_options(parser)`` adds ``--profile NAME|PATH`` (:mod:`learning.profile`;
default ``best``) and one option per setting a user changes often; every option defaults to
"as the profile says". :func:`profile_from_args` reads the profile and applies the options
given, through the profile's own checks, so each command applies a profile the same way.
"""

from __future__ import annotations

import argparse

from learning.profile import DEFAULT_PROFILE, Profile

#: option destination -> profile setting it overrides
OVERRIDES = {
    "pocket": "world.pocket", "keeper": "world.keeper",
    "identify_starts": "identify.starts", "identify_trials": "identify.trials",
    "identify_steps": "identify.steps", "thresholds": "identify.thresholds",
    "learner": "learner.learner", "alpha": "learner.alpha", "alpha_end": "learner.alpha_end",
    "alpha_restart": "learner.alpha_restart", "alpha_span": "learner.alpha_span",
    "hold_on": "learner.hold_on", "lem_levels": "learner.lem_levels",
    "lem_max_trials": "learner.lem_max_trials", "consistent": "learner.consistent",
    "reward_collision": "learner.reward_collision", "lam": "learner.lam",
    "batch": "learner.batch",
    "mode": "schedule.mode", "dim": "schedule.dim", "trials": "schedule.trials",
    "max_speed": "schedule.max_speed", "window": "schedule.window",
    "patience": "schedule.patience",
}


def add_profile_options(p: argparse.ArgumentParser, run: bool = True) -> None:
    """``--profile`` and the overrides; ``run=False`` gives only the world's (``--pocket``,
    ``--keeper``), for commands that evaluate a policy."""
    flag = argparse.BooleanOptionalAction
    p.add_argument("--profile", default=None,
                   help=f"learner set-up: a name in configs/profiles or a .toml file "
                        f"(default {DEFAULT_PROFILE})")
    g = p.add_argument_group("profile overrides (default: as the profile says)")
    g.add_argument("--pocket", action=flag, default=None, help="the ball-pocket world")
    g.add_argument("--keeper", default=None, help="the keeper's rule: box, guard or line")
    if not run:
        return
    g.add_argument("--identify-starts", choices=("full", "mixed"), default=None,
                   help="where the identification explores from")
    g.add_argument("--identify-trials", type=int, default=None,
                   help="exploration trials of the identification")
    g.add_argument("--identify-steps", type=int, default=None,
                   help="control periods per exploration trial")
    g.add_argument("--thresholds", choices=("tercile", "kmeans"), default=None,
                   help="the quantiser's threshold rule")
    g.add_argument("--learner", choices=("modular", "plain"), default=None)
    g.add_argument("--alpha", type=float, default=None, help="learning rate (its start)")
    g.add_argument("--alpha-end", type=float, default=None,
                   help="the learning rate falls linearly to this")
    g.add_argument("--alpha-restart", action=flag, default=None,
                   help="the fall restarts at each change of speed or dimension")
    g.add_argument("--alpha-span", type=int, default=None, help="trials the fall lasts")
    g.add_argument("--hold-on", default=None,
                   help="leading components whose change ends a held action, e.g. "
                        "'ball=1,goal=2'; 'none': any change of the discrete state")
    g.add_argument("--lem-levels", default=None,
                   help="easy-mission start difficulties, comma-separated, e.g. 0,0.5,1")
    g.add_argument("--lem-max-trials", type=int, default=None,
                   help="easy missions: trials at a level before moving on anyway")
    g.add_argument("--consistent", action=flag, default=None,
                   help="the consistent Bellman operator on self-transitions")
    g.add_argument("--reward-collision", type=float, default=None,
                   help="reward on entering a contact with the keeper")
    g.add_argument("--lam", type=float, default=None, help="offline lambda-returns")
    g.add_argument("--batch", type=int, default=None, help="trials simulated at once")
    g.add_argument("--mode", choices=("fixed", "proposed"), default=None)
    g.add_argument("--dim", type=int, default=None, help="(starting) keeper dimension")
    g.add_argument("--trials", type=int, default=None, help="training trials")
    g.add_argument("--max-speed", type=float, default=None, help="top of the speed schedule")
    g.add_argument("--window", type=int, default=None, help="the scheduler's window, trials")
    g.add_argument("--patience", type=int, default=None,
                   help="trials without improvement before the scheduler calls it stuck")
    g.add_argument("--criterion", type=float, default=None,
                   help="the scheduler's criterion for the run's mode")


def profile_from_args(args: argparse.Namespace) -> Profile:
    """The profile of ``--profile`` with every option given applied (ProfileError, a
    ValueError, says what to fix)."""
    from learning.policy import parse_hold_on

    prof = Profile.load(getattr(args, "profile", None))
    over = {}
    for dest, key in OVERRIDES.items():
        v = getattr(args, dest, None)
        if v is None:
            continue
        if dest == "hold_on":
            v = None if v.strip().lower() == "none" else parse_hold_on(v)
        elif dest == "lem_levels":
            try:
                v = tuple(float(x) for x in v.split(","))
            except ValueError:
                raise ValueError(f"--lem-levels: expected comma-separated numbers like "
                                 f"'0,0.5,1', got {v!r}") from None
        over[key] = v
    prof = prof.replace(over)
    if getattr(args, "criterion", None) is not None:
        prof = prof.replace({f"schedule.criterion_{prof.schedule.mode}": args.criterion})
    return prof

"""The ``soccerbot`` command line.

Each sub-command lives in its own module under ``robot/commands/`` with a
``register(subparsers)`` function that adds its parser and sets ``func``; the module is imported
only when the command line is built, and nothing heavy is imported before a command runs.
Errors a user can fix (bad config, missing file, a device that cannot be opened, an optional
dependency that is not installed) end the program with one line that says what to fix and exit
code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Sub-command modules, in the order ``soccerbot --help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "demo",
    "sim",
    "train",
    "run",
    "logs",
    "replay",
    "can_check",
    "reproduce",
    "evaluate",
    "calibrate",
    "identify",
    "collect",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="soccerbot",
        description="Vision-based 4WS soccer robot that learns to shoot past a goalkeeper.",
        fromfile_prefix_chars="@",  # soccerbot train @FILE reads options from FILE
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"robot.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from hal.errors import ConfigError, HalError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except (ConfigError, HalError, FileNotFoundError) as err:
        print(f"soccerbot {args.command}: error: {err}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as err:
        line = missing_extra(err)
        if line is None:
            raise
        print(f"soccerbot {args.command}: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"soccerbot {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


def missing_extra(err: ModuleNotFoundError) -> str | None:
    """The one-line error for a missing optional dependency (None: not one of ours)."""
    from hal.registry import EXTRAS

    top = (err.name or "").split(".")[0]
    if top not in EXTRAS:
        return None
    return (f"this needs {top}, which is not installed; install the '{EXTRAS[top]}' extra: "
            f"pip install 'soccerbot[{EXTRAS[top]}]'")


if __name__ == "__main__":
    sys.exit(main())

"""``soccerbot logs info FILE`` and ``soccerbot logs recover IN OUT``."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("logs", help="inspect and repair MCAP recordings")
    cmds = p.add_subparsers(dest="logs_command", metavar="ACTION", required=True)
    info = cmds.add_parser("info", help="topics, message counts, duration and sizes of a file")
    info.add_argument("file", help="an .mcap file")
    info.set_defaults(func=run_info)
    rec = cmds.add_parser("recover", help="rebuild an indexed file from one whose writer "
                                          "was killed (keeps every complete chunk)")
    rec.add_argument("input", help="the damaged or cut-short .mcap file")
    rec.add_argument("output", help="the new .mcap file to write")
    rec.set_defaults(func=run_recover)


def run_info(args: argparse.Namespace) -> int:
    from logs.errors import LogError
    from logs.info import file_info, format_info

    try:
        print(format_info(file_info(args.file)))
    except LogError as err:
        print(f"soccerbot logs info: error: {err}", file=sys.stderr)
        return 2
    return 0


def run_recover(args: argparse.Namespace) -> int:
    from logs.errors import LogError
    from logs.recover import recover

    try:
        r = recover(args.input, args.output)
    except (LogError, ValueError) as err:
        print(f"soccerbot logs recover: error: {err}", file=sys.stderr)
        return 2
    state = "data complete" if r.complete else "cut short"
    print(f"{args.input}: {state}; kept {r.messages} messages in {r.chunks} chunks "
          f"({r.good_bytes} of {r.input_bytes} bytes readable)")
    if r.damage:
        print(f"  stopped at: {r.damage}")
    if r.orphans:
        print(f"  dropped {r.orphans} messages whose channel definition was lost")
    print(f"wrote {args.output}")
    return 0

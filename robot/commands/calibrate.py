"""``soccerbot calibrate``: propose HSV thresholds for one object from example images.

Method (see :mod:`perception.calibration`): in each image the object is either *marked* by a
mask image (``--mask``, one per image, non-zero = object) or *dominant* (the most common
strongly coloured hue, e.g. a close-up of the ball). The object's pixels give a range at
robust percentiles widened by a margin. The result is a calibration file: the ``--base``
calibration (default: the simulator's) with that object's ranges replaced. When masks are
given, the command also reports how much of the object the proposal captures and how many
other pixels it lets in, so a bad proposal is visible before it is used.

Example::

    soccerbot calibrate ball1.png ball2.png --object ball --out robot-colors.json
    soccerbot calibrate frame.png --mask frame-goal.png --object goal \
        --base robot-colors.json --out robot-colors.json
"""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="propose colour thresholds from example images")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="images showing the object")
    p.add_argument("--object", required=True, choices=("ball", "goal", "robot"),
                   help="which object the images show")
    p.add_argument("--mask", nargs="+", default=None, metavar="MASK",
                   help="one mask image per IMAGE (non-zero = the object); default: the "
                        "object is the dominant colour")
    p.add_argument("--base", default=None, help="calibration to start from (default: the "
                                                "simulator's perception/data/colors.json)")
    p.add_argument("--out", default=None, help="write the calibration here (default: print)")
    p.set_defaults(func=run)


def _read_rgb(path: str):
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read image {path!r} (missing or not an image)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _read_mask(path: str, shape):
    import cv2

    m = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise FileNotFoundError(f"cannot read mask {path!r} (missing or not an image)")
    if m.shape != shape:
        raise ValueError(f"mask {path!r} is {m.shape[1]}x{m.shape[0]}, its image is "
                         f"{shape[1]}x{shape[0]}; they must match")
    return m > 0


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from perception.calibration import (
        default_calibration,
        load_calibration,
        propose_ranges,
        save_calibration,
    )

    try:
        if args.mask is not None and len(args.mask) != len(args.images):
            raise ValueError(f"give one --mask per image: {len(args.images)} images, "
                             f"{len(args.mask)} masks")
        base = load_calibration(args.base) if args.base else default_calibration()
        rgbs = [_read_rgb(p) for p in args.images]
        hsvs = [cv2.cvtColor(im, cv2.COLOR_RGB2HSV) for im in rgbs]
        masks = ([_read_mask(m, im.shape[:2]) for m, im in zip(args.mask, rgbs)]
                 if args.mask else [None] * len(rgbs))
        rng = propose_ranges(hsvs, masks)
    except ValueError as err:
        print(f"soccerbot calibrate: error: {err}", file=sys.stderr)
        return 2
    cal = base.replace(**{args.object: (rng,)})
    print(f"{args.object}: h {rng.h_lo}..{rng.h_hi}, s {rng.s_lo}..{rng.s_hi}, "
          f"v {rng.v_lo}..{rng.v_hi} (OpenCV HSV scales)", file=sys.stderr)
    if args.mask:
        hit = other = obj = rest = 0
        for hsv, m in zip(hsvs, masks):
            sel = np.zeros(m.shape, bool)
            for lo, hi in cal.bounds(args.object):
                sel |= cv2.inRange(hsv, lo, hi) > 0
            hit += int((sel & m).sum())
            other += int((sel & ~m).sum())
            obj += int(m.sum())
            rest += int((~m).sum())
        print(f"captures {hit / max(obj, 1):.1%} of the marked pixels, lets in "
              f"{other / max(rest, 1):.2%} of the others", file=sys.stderr)
    if args.out:
        save_calibration(cal, args.out)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(json.dumps(cal.to_mapping(), indent=2))
    return 0

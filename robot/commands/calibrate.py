"""``soccerbot calibrate``: propose the colour thresholds of the ball, the goal and the keeper
jointly (:mod:`perception.proposal`), from frames in which they are marked.

Frames and marks:

* ``IMAGE... --masks DIR``: for each image ``NAME.png``, ``DIR/NAME-ball.png``,
  ``DIR/NAME-goal.png`` and ``DIR/NAME-robot.png`` (non-zero = the object; an all-black
  image where it is not in view; no file where it is not marked, so that the frame says
  nothing about its colours); an optional ``DIR/NAME-unknown.png`` marks pixels that are
  neither an object nor background.
* ``--log FILE``: ``--frames`` frames spread over a recorded log's camera topic, marked by
  ``--marks``:

  - ``truth`` (simulator logs; the default when the log holds ``/sim/ground_truth``): the
    recorded poses of the learner, the ball and the keeper, projected through the camera
    model: each object's visible silhouette, exactly.
  - ``perception`` (a robot's own log): perception with ``--base`` finds the objects; the
    frames in which it finds the most are marked from the features' geometry
    (:func:`perception.proposal.feature_marks`: the dominant colour in the ball's disc, the
    goal's corner polygon and the keeper's box). The marks come from the fitted shapes, not
    from the base thresholds, so a base that finds only part of an object still marks its
    middle; run again with ``--base`` the result to refine. An object it finds in no frame keeps
    the base calibration's range.
  - ``--masks DIR`` instead: masks named by the frame's sequence number,
    ``DIR/<sequence>-ball.png`` ... ``--export DIR`` writes the chosen frames as
    ``<sequence>.png`` with the marks used beside them, to check or correct.
* ``IMAGE... --object NAME [--mask MASK...]``: one object, marked by one mask per image or,
  without masks, as the images' dominant colour (a close-up); every other pixel counts as
  not that object, and the others' ranges come from ``--base`` (the new range must not
  overlap them).

The result is the ``--base`` calibration (default: the simulator's) with the proposed ranges.
Per object it reports the share of its own pixels its range takes and of every other
object's and the background's; ranges that overlap, or that cannot separate an object from
the others, are refused with the reason (exit 2) and nothing is written.

Example::

    soccerbot calibrate --log run.mcap --marks perception --out robot-colors.json
    soccerbot calibrate f1.png f2.png --masks marks/ --out robot-colors.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

OBJECTS = ("ball", "goal", "robot")
#: The longest time between a frame and the ground truth that marks it (ns).
TRUTH_SKEW_NS = 10_000_000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="propose colour thresholds from marked frames")
    p.add_argument("images", nargs="*", metavar="IMAGE", help="frames showing the objects")
    p.add_argument("--masks", default=None, metavar="DIR",
                   help="folder of masks NAME-ball.png, NAME-goal.png, NAME-robot.png per frame "
                        "(NAME: the image's name, or a log frame's sequence number)")
    p.add_argument("--log", default=None, metavar="FILE", help="take the frames from this MCAP log")
    p.add_argument("--marks", choices=("auto", "truth", "perception"), default="auto",
                   help="with --log: how the objects are marked (default: truth when the log "
                        "holds /sim/ground_truth, else perception)")
    p.add_argument("--frames", type=int, default=20, help="with --log: frames to use (20)")
    p.add_argument("--topic", default="/camera/image", help="with --log: the camera topic")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="with --log: write the frames used and their marks here")
    p.add_argument("--object", default=None, choices=OBJECTS,
                   help="propose this object's range only")
    p.add_argument("--mask", nargs="+", default=None, metavar="MASK",
                   help="with --object: one mask per IMAGE (non-zero = the object); default: "
                        "the object is the dominant colour")
    p.add_argument("--base", default=None, help="calibration to start from (default: the "
                                                "simulator's perception/data/colors.json)")
    p.add_argument("--out", default=None, help="write the calibration here (default: print)")
    p.set_defaults(func=run)


def _read_rgb(path):
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read image {str(path)!r} (missing or not an image)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _read_mask(path, shape):
    import cv2

    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise FileNotFoundError(f"cannot read mask {str(path)!r} (missing or not an image)")
    if m.shape != shape:
        raise ValueError(f"mask {str(path)!r} is {m.shape[1]}x{m.shape[0]}, its image is "
                         f"{shape[1]}x{shape[0]}; they must match")
    return m > 0


def _dir_masks(folder: Path, name: str, shape):
    """The marks of frame ``name`` in ``folder``: the masks found, and unknown or None."""
    if not folder.is_dir():
        raise FileNotFoundError(f"mask folder {str(folder)!r} does not exist")
    marks = {o: _read_mask(folder / f"{name}-{o}.png", shape) for o in OBJECTS
             if (folder / f"{name}-{o}.png").exists()}
    if not marks:
        raise ValueError(f"{folder}: no {name}-ball.png, {name}-goal.png or {name}-robot.png; "
                         "draw the objects' masks (an all-black image where one is not in "
                         "view)")
    unk = folder / f"{name}-unknown.png"
    return marks, _read_mask(unk, shape) if unk.exists() else None


def _log_frames(path: str, topic: str):
    """Every frame of the log's camera topic, ``(stamp_ns, sequence, encoded bytes)``."""
    from logs import read_messages

    frames = [(m.stamp_ns, m.sequence, m.value) for m in read_messages(path, topic, raw=True)]
    if not frames:
        raise ValueError(f"{path}: no frames on {topic} (record the camera, or give --topic)")
    return frames


def _spread(items: list, n: int) -> list:
    """``n`` items spread evenly over ``items`` (all when there are fewer)."""
    if len(items) <= n:
        return list(items)
    return [items[round(i * (len(items) - 1) / (n - 1))] if n > 1 else items[0]
            for i in range(n)]


def _truth_marks(path: str, frames: list, n: int):
    """Frames marked by the recorded ground truth: ``[(sequence, rgb, marks, None)]``."""
    import bisect

    from logs import read_messages
    from logs.reader import decode_image
    from sim.camera import DEFAULT_CAMERA
    from sim.silhouettes import visible_masks

    truth = [(m.stamp_ns, m.value) for m in read_messages(path, "/sim/ground_truth")]
    if not truth:
        raise ValueError(f"{path}: no /sim/ground_truth messages for --marks truth (a "
                         "simulator run records them; for a robot's log use --marks "
                         "perception or --masks)")
    def poses(gt):
        ok = isinstance(gt, dict) and all(
            isinstance(gt.get(o), list) and len(gt[o]) >= n and None not in gt[o][:n]
            for o, n in (("learner", 3), ("ball", 2), ("keeper", 3)))
        return gt if ok else None

    truth = [(t, poses(gt)) for t, gt in truth]
    truth = [(t, gt) for t, gt in truth if gt is not None]
    if not truth:
        raise ValueError(f"{path}: no /sim/ground_truth message holds the learner's, the "
                         "ball's and the keeper's poses ([x, y, yaw], [x, y], [x, y, yaw])")
    stamps = [t for t, _ in truth]
    usable = []
    for stamp, seq, data in frames:
        k = bisect.bisect_left(stamps, stamp)
        near = min((j for j in (k - 1, k) if 0 <= j < len(truth)),
                   key=lambda j: abs(stamps[j] - stamp))
        if abs(stamps[near] - stamp) <= TRUTH_SKEW_NS:
            usable.append((seq, data, truth[near][1]))
    if not usable:
        raise ValueError(f"{path}: no frame has ground truth within "
                         f"{TRUTH_SKEW_NS / 1e6:.0f} ms of its stamp (use --marks perception)")
    out = []
    for seq, data, gt in _spread(usable, n):
        rgb = decode_image(data)
        cam = DEFAULT_CAMERA.with_resolution(rgb.shape[1], rgb.shape[0])
        out.append((seq, rgb, visible_masks(cam, gt["learner"][:3], gt["ball"][:2],
                                            gt["keeper"][:3]), None))
    return out


def _perception_marks(frames: list, n: int, base):
    """Frames marked by perception's features: ``[(sequence, rgb, marks, unknown)]``, the
    frames that show the most objects first."""
    import cv2

    from logs.reader import decode_image
    from perception import extract_features
    from perception.proposal import feature_marks

    tried = _spread(frames, 4 * n)  # up to 4n frames spread over the log
    found = []
    counts = dict.fromkeys(OBJECTS, 0)
    for k, (_, seq, data) in enumerate(tried):
        rgb = decode_image(data)
        f = extract_features(rgb, base)
        seen = [o for o, v in zip(OBJECTS, (f.ball_visible, f.goal_visible, f.robot_visible))
                if v]
        for o in seen:
            counts[o] += 1
        if seen:
            found.append((-len(seen), k, seq, rgb, f))
    if not found:
        raise ValueError(f"perception with the base calibration finds no object in any of "
                         f"{len(tried)} frames: start from a calibration that finds them "
                         "(--base), or mark frames with --masks")
    chosen = sorted(sorted(found)[:n], key=lambda item: item[1])  # most objects, in time order
    out = []
    for _, _, seq, rgb, f in chosen:
        marks, unknown = feature_marks(f, cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV), base)
        out.append((seq, rgb, marks, unknown))
    return out, counts, len(tried)


def _export(folder: str, marked: list) -> None:
    import cv2

    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    for seq, rgb, marks, unknown in marked:
        cv2.imwrite(str(d / f"{seq}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        extra = {"unknown": unknown} if unknown is not None else {}
        for name, m in {**marks, **extra}.items():
            cv2.imwrite(str(d / f"{seq}-{name}.png"), m.astype("uint8") * 255)


def _frames(args, base) -> tuple[list, str]:
    """The marked frames ``[(name, rgb, marks, unknown)]`` and how they were marked."""
    if args.log:
        if args.images or args.object or args.mask:
            raise ValueError("--log takes its frames from the log: give no IMAGE, --object "
                             "or --mask with it")
        if args.frames < 1:
            raise ValueError(f"--frames must be >= 1, got {args.frames}")
        frames = _log_frames(args.log, args.topic)
        if args.masks:
            from logs.reader import decode_image

            marked = []
            for _, seq, data in frames:
                if any((Path(args.masks) / f"{seq}-{o}.png").exists() for o in OBJECTS):
                    rgb = decode_image(data)
                    marked.append((seq, rgb, *_dir_masks(Path(args.masks), str(seq),
                                                         rgb.shape[:2])))
            if not marked:
                raise ValueError(f"{args.masks}: no masks named <sequence>-<object>.png for "
                                 f"the frames of {args.log} (--export DIR writes the frames)")
            return marked, f"masks of {len(marked)} frames"
        rule = args.marks
        if rule == "auto":
            from logs import read_messages

            truth = next(iter(read_messages(args.log, "/sim/ground_truth")), None)
            rule = "truth" if truth is not None else "perception"
        if rule == "truth":
            marked = _truth_marks(args.log, frames, args.frames)
            how = f"{len(marked)} of {len(frames)} frames marked by truth"
        else:
            marked, counts, tried = _perception_marks(frames, args.frames, base)
            seen = ", ".join(f"the {'keeper' if o == 'robot' else o} in {c}"
                             for o, c in counts.items())
            how = (f"{len(marked)} of {len(frames)} frames marked by perception (of {tried} "
                   f"frames looked at, the base calibration found {seen})")
        if args.export:
            _export(args.export, marked)
        return marked, how
    if not args.images:
        raise ValueError("give IMAGE files (with --masks DIR or --object), or --log FILE")
    if args.masks and (args.object or args.mask):
        raise ValueError("--masks marks every object; --object with --mask marks one")
    if not args.masks and not args.object:
        raise ValueError("mark the objects: --masks DIR (all three), or --object NAME with "
                         "one --mask per image (or none: the object is the dominant colour)")
    if args.mask is not None and len(args.mask) != len(args.images):
        raise ValueError(f"give one --mask per image: {len(args.images)} images, "
                         f"{len(args.mask)} masks")
    marked = []
    for i, path in enumerate(args.images):
        rgb = _read_rgb(path)
        if args.masks:
            marked.append((Path(path).stem, rgb, *_dir_masks(Path(args.masks), Path(path).stem,
                                                             rgb.shape[:2])))
        else:
            marked.append((Path(path).stem, rgb, _one_object(args, i, rgb), None))
    return marked, f"{len(marked)} images"


def _one_object(args, i: int, rgb) -> dict:
    import cv2

    from perception.proposal import dominant_hue_mask

    if args.mask:
        return {args.object: _read_mask(args.mask[i], rgb.shape[:2])}
    return {args.object: dominant_hue_mask(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV))}


def run(args: argparse.Namespace) -> int:
    import cv2

    from logs import LogError
    from perception.calibration import default_calibration, load_calibration, save_calibration
    from perception.proposal import propose

    try:
        base = load_calibration(args.base) if args.base else default_calibration()
        marked, how = _frames(args, base)
        hsvs = [cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV) for _, rgb, _, _ in marked]
        masks = [m for _, _, m, _ in marked]
        kept = [o for o in OBJECTS if not any(o in m for m in masks)]
        prop = propose(hsvs, masks, fixed={o: getattr(base, o) for o in kept},
                       unknown=[u for _, _, _, u in marked])
    except (ValueError, FileNotFoundError, LogError) as err:
        print(f"soccerbot calibrate: error: {err}", file=sys.stderr)
        return 2
    print(f"calibrating from {how} (OpenCV HSV scales)", file=sys.stderr)
    print(prop.report(), file=sys.stderr)
    for o in kept:
        print(f"{o}: not marked in any frame; the base calibration's range is kept",
              file=sys.stderr)
    if prop.problems:
        print("soccerbot calibrate: error: thresholds refused (nothing written): "
              f"{prop.problems[0]}", file=sys.stderr)
        return 2
    cal = base.replace(**{o: (r,) for o, r in prop.ranges.items()})
    if args.out:
        save_calibration(cal, args.out)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(json.dumps(cal.to_mapping(), indent=2))
    return 0

"""Calibration files, the joint proposal of thresholds and ``soccerbot calibrate``, from
images with masks and from recorded logs (marked by the ground truth or by perception)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from perception import extract_features
from perception.calibration import (
    Calibration,
    HsvRange,
    default_calibration,
    load_calibration,
    save_calibration,
)
from perception.proposal import dominant_hue_mask, overlap, propose
from robot.cli import main
from sim.camera import DEFAULT_CAMERA
from sim.testing import scenes as S

CAM = DEFAULT_CAMERA
N_CAL, N_TEST = 20, 300


def test_calibration_round_trips_through_a_file(tmp_path):
    cal = default_calibration().replace(ball=(HsvRange(170, 10, 100, 255, 50, 255),))
    save_calibration(cal, tmp_path / "c.json")
    back = load_calibration(tmp_path / "c.json")
    assert back == cal
    assert len(back.bounds("ball")) == 2  # a wrapping hue range becomes two inRange boxes


@pytest.mark.parametrize("change, match", [
    ({"hfov": 60}, "unknown calibration keys"),
    ({"objects": {"ball": []}}, "exactly"),
    ({"objects": {"ball": [{"h": [1, 2], "x": 1}], "goal": [{"h": [1, 2]}],
                  "robot": [{"h": [1, 2]}]}}, "unknown HSV range keys"),
    ({"objects": {"ball": [{"h": [1, 200]}], "goal": [{"h": [1, 2]}],
                  "robot": [{"h": [1, 2]}]}}, "0..179"),
    ({"hfov_deg": 0.0}, "hfov_deg"),
])
def test_bad_calibration_file_is_a_clear_error(tmp_path, change, match):
    data = default_calibration().to_mapping()
    data.update(change)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=match):
        load_calibration(path)


def test_calibration_needs_ranges_for_every_object():
    with pytest.raises(ValueError, match="ball"):
        Calibration(ball=(), goal=default_calibration().goal, robot=default_calibration().robot)


# --- rendered frames with a real camera's faults ---------------------------------------------
@pytest.fixture(scope="module")
def faulted():
    """320 pybullet scenes with :data:`scenes.CAMERA_FAULTS`: the first 20 calibrate, the
    other 300 check perception (rendered once for the module)."""
    pytest.importorskip("pybullet", reason="rendered scenes need the 'sim' extra (pybullet)")
    from sim.world import PybulletWorld

    sc = S.sample_scenes(np.random.default_rng(31), N_CAL + N_TEST)
    with PybulletWorld() as world:
        clean = S.render_images(world, CAM, sc)
    rng = np.random.default_rng(5)
    imgs = [S.camera_faults(im, rng) for im in clean]
    test = {k: v[N_CAL:] for k, v in sc.items()}
    return sc, imgs, test, S.occlusion(CAM, test)


def _check_perception(faulted, cal):
    sc, imgs, test, occ = faulted
    r = S.score(CAM, test, [extract_features(im, cal) for im in imgs[N_CAL:]], occ)
    assert r["visibility_agree"] >= 0.95, r
    assert r["centroid_px_median"] <= 2.0, r
    assert r["goal_corner_px_p95"] <= 6.0, r
    return r


def _masks(sc, i, offset_px: int):
    """The visible silhouettes of scene i drawn ``offset_px`` outside (> 0) or inside."""
    k = np.ones((2 * abs(offset_px) + 1,) * 2, np.uint8)
    grow = cv2.dilate if offset_px > 0 else cv2.erode
    return {n: grow(m.astype(np.uint8), k) > 0 for n, m in S.visible_masks(CAM, sc, i).items()}


@pytest.mark.parametrize("offset_px", [-1, 1], ids=["masks-1px-inside", "masks-1px-outside"])
def test_joint_thresholds_keep_perception_accurate_under_camera_faults(faulted, offset_px):
    sc, imgs, _, _ = faulted
    hsvs = [cv2.cvtColor(im, cv2.COLOR_RGB2HSV) for im in imgs[:N_CAL]]
    prop = propose(hsvs, [_masks(sc, i, offset_px) for i in range(N_CAL)])
    assert not prop.problems, prop.report()
    for k in ("ball", "goal", "robot"):
        assert prop.accepted[k][k] >= 0.99, prop.report()
        assert max(a for c, a in prop.accepted[k].items() if c != k) <= 0.001, prop.report()
    _check_perception(faulted, default_calibration().replace(
        **{k: (r,) for k, r in prop.ranges.items()}))


def test_simulator_thresholds_miss_the_targets_under_these_faults(faulted):
    """The faults are those a calibration must correct: the simulator's thresholds lose the
    ball in some frames and the goal's corners."""
    sc, imgs, test, occ = faulted
    r = S.score(CAM, test, [extract_features(im) for im in imgs[N_CAL:]], occ)
    assert r["visibility_agree"] < 0.95 or r["goal_corner_px_p95"] > 6.0, r


def _write_log(path, imgs, sc, n, truth: bool):
    from logs.recorder import Recorder, RecorderConfig

    with Recorder(path, RecorderConfig(image_queue_size=1000, queue_size=1000)) as rec:
        for i in range(n):
            t = 1_000_000_000 + i * 33_000_000
            rec.write_image("/camera/image", imgs[i], t, seq=100 + i)
            if truth:
                a = [float(v) for v in S.scene_args(sc, i)]
                rec.write("/sim/ground_truth", {"learner": a[0:3], "ball": a[3:5],
                                                "keeper": a[5:8], "events": []}, t)


@pytest.fixture(scope="module")
def logs_(faulted, tmp_path_factory):
    """A simulator log of the 20 calibration frames with ground truth, and the same frames
    without it (as a robot records them)."""
    sc, imgs, _, _ = faulted
    d = tmp_path_factory.mktemp("logs")
    _write_log(d / "sim.mcap", imgs, sc, N_CAL, truth=True)
    _write_log(d / "robot.mcap", imgs, sc, N_CAL, truth=False)
    return d / "sim.mcap", d / "robot.mcap"


def test_calibrate_from_a_simulator_log_marked_by_its_ground_truth(faulted, logs_, tmp_path,
                                                                   capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--log", str(logs_[0]), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "20 of 20 frames marked by truth" in err and "wrote" in err
    assert "takes 100.0 % of its" in err or "takes 99." in err
    _check_perception(faulted, load_calibration(out))


def test_calibrate_from_a_robot_log_marks_the_objects_by_perception(faulted, logs_, tmp_path,
                                                                   capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--log", str(logs_[1]), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "marked by perception" in err
    _check_perception(faulted, load_calibration(out))


def test_exported_log_frames_and_marks_calibrate_the_same(logs_, tmp_path, capsys):
    exp, a, b = tmp_path / "marks", tmp_path / "a.json", tmp_path / "b.json"
    assert main(["calibrate", "--log", str(logs_[0]), "--export", str(exp), "--out",
                 str(a)]) == 0
    assert (exp / "100.png").exists() and (exp / "100-goal.png").exists()
    assert main(["calibrate", "--log", str(logs_[0]), "--masks", str(exp), "--out",
                 str(b)]) == 0
    assert "masks of 20 frames" in capsys.readouterr().err
    frames = sorted(str(p) for p in exp.glob("*.png") if "-" not in p.stem)
    c = tmp_path / "c.json"
    assert main(["calibrate", *frames, "--masks", str(exp), "--out", str(c)]) == 0
    assert load_calibration(a) == load_calibration(b) == load_calibration(c)


def test_an_object_perception_never_finds_keeps_the_base_range(faulted, logs_, tmp_path,
                                                                capsys):
    base = default_calibration().replace(robot=(HsvRange(90, 91, 250, 255, 250, 255),))
    save_calibration(base, tmp_path / "base.json")  # finds no keeper
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--log", str(logs_[1]), "--base", str(tmp_path / "base.json"),
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the keeper in 0" in err and "robot: not marked in any frame" in err
    cal = load_calibration(out)
    assert cal.robot == base.robot and cal.ball != base.ball


def test_truth_marks_on_a_log_without_ground_truth_are_a_clear_error(logs_, capsys):
    assert main(["calibrate", "--log", str(logs_[1]), "--marks", "truth"]) == 2
    err = capsys.readouterr().err
    assert "no /sim/ground_truth" in err and "--marks perception" in err


# --- small synthetic cases ------------------------------------------------------------------
def _flat(colours: dict[str, tuple[int, int, int]], bg=(26, 115, 31)):
    """A 60x90 image with one 20x20 square per object (left to right), and its masks."""
    img = np.zeros((60, 90, 3), np.uint8)
    img[:] = bg
    masks = {}
    for k, (name, rgb) in enumerate(colours.items()):
        m = np.zeros((60, 90), bool)
        m[20:40, 5 + 30 * k:25 + 30 * k] = True
        img[m] = rgb
        masks[name] = m
    return cv2.cvtColor(img, cv2.COLOR_RGB2HSV), masks


def test_objects_of_one_colour_are_refused_with_the_reason():
    hsv, masks = _flat({"ball": (255, 102, 0), "goal": (255, 102, 0), "robot": (217, 26, 191)})
    prop = propose([hsv], [masks])
    assert prop.problems
    assert any("ball" in p and "goal" in p for p in prop.problems), prop.problems


def test_a_frame_says_nothing_of_the_objects_it_does_not_mark():
    hsv, masks = _flat({"ball": (255, 102, 0), "goal": (242, 217, 13), "robot": (217, 26, 191)})
    # the first frame marks the ball and the goal only: its keeper is not background for the
    # keeper (the second frame marks it), but it is for the ball and the goal
    prop = propose([hsv, hsv], [{"ball": masks["ball"], "goal": masks["goal"]}, masks])
    assert not prop.problems, prop.report()
    assert prop.accepted["robot"]["robot"] == 1.0
    assert prop.accepted["robot"]["background"] == 0.0
    # marked nowhere as the keeper, the keeper's colour is background against the others
    alone = propose([hsv], [{"ball": masks["ball"], "goal": masks["goal"]}])
    assert set(alone.ranges) == {"ball", "goal"} and not alone.problems


def test_a_hue_range_through_red_wraps_and_stays_clear_of_orange():
    rng = np.random.default_rng(0)
    hsv, masks = _flat({"ball": (255, 102, 0), "goal": (242, 217, 13), "robot": (230, 0, 60)})
    # the keeper's red straddles hue 0: half its pixels at 176..179, half at 0..3
    r = masks["robot"]
    hsv[r, 0] = rng.choice([176, 177, 178, 179, 0, 1, 2, 3], int(r.sum())).astype(np.uint8)
    prop = propose([hsv], [masks])
    assert not prop.problems, prop.report()
    rr = prop.ranges["robot"]
    assert rr.h_lo > rr.h_hi and rr.h_lo <= 176 and rr.h_hi >= 3  # wraps through red
    assert overlap(rr, prop.ranges["ball"]) is None
    assert prop.accepted["robot"]["robot"] == 1.0 and prop.accepted["ball"]["robot"] == 0.0


def _scene_with_masks(n=6, seed=5):
    sc = S.sample_scenes(np.random.default_rng(seed), n)
    return [S.synthetic_image(CAM, sc, i) for i in range(n)]


def _shift_hue(img, dh):
    """The same scene with every hue rotated by dh (a camera whose colours differ)."""
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    hsv[..., 0] = (hsv[..., 0].astype(int) + dh) % 180
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def _default_marks(img):
    """The objects marked by the default thresholds on an unshifted frame (a labeller)."""
    hsv0 = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    return {n: np.any([cv2.inRange(hsv0, lo, hi) > 0 for lo, hi in
                       default_calibration().bounds(n)], axis=0) for n in ("ball", "goal", "robot")}


def test_proposed_ranges_from_marked_images_recover_shifted_colours():
    base = _scene_with_masks()
    imgs = [_shift_hue(im, 40) for im in base]
    ref = [extract_features(im) for im in base]
    prop = propose([cv2.cvtColor(im, cv2.COLOR_RGB2HSV) for im in imgs],
                   [_default_marks(im) for im in base])
    assert not prop.problems, prop.report()
    new = default_calibration().replace(**{k: (r,) for k, r in prop.ranges.items()})
    assert extract_features(imgs[0]).vector().tolist() != ref[0].vector().tolist()
    for im, r in zip(imgs, ref):
        np.testing.assert_allclose(extract_features(im, new).vector(), r.vector(), atol=0.02)


def test_dominant_colour_marks_the_object_in_a_close_up():
    img = np.zeros((60, 80, 3), np.uint8)
    img[:] = (40, 40, 40)
    img[10:50, 10:70] = (255, 102, 0)  # a close-up of the ball
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    prop = propose([hsv], [{"ball": dominant_hue_mask(hsv)}])
    rng = prop.ranges["ball"]
    assert rng.h_lo <= 12 <= rng.h_hi and not prop.problems


def test_no_coloured_pixels_is_a_clear_error():
    grey = cv2.cvtColor(np.full((40, 40, 3), 128, np.uint8), cv2.COLOR_RGB2HSV)
    with pytest.raises(ValueError, match="no strongly coloured pixels"):
        dominant_hue_mask(grey)


def _save_frames(tmp_path, imgs, marks):
    paths = []
    (tmp_path / "m").mkdir(exist_ok=True)
    for i, (im, mk) in enumerate(zip(imgs, marks)):
        p = tmp_path / f"f{i}.png"
        cv2.imwrite(str(p), cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
        for name, m in mk.items():
            cv2.imwrite(str(tmp_path / "m" / f"f{i}-{name}.png"), m.astype(np.uint8) * 255)
        paths.append(str(p))
    return paths


def test_calibrate_command_writes_a_usable_calibration(tmp_path, capsys):
    base = _scene_with_masks(3)
    paths = _save_frames(tmp_path, [_shift_hue(im, 40) for im in base],
                         [_default_marks(im) for im in base])
    out = tmp_path / "cal.json"
    assert main(["calibrate", *paths, "--masks", str(tmp_path / "m"), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    for name in ("ball", "goal", "robot"):
        assert f"{name}: h " in err  # each object's range and what it takes
    assert "of the others' pixels" in err and "wrote" in err
    new = load_calibration(out)
    f = extract_features(_shift_hue(base[0], 40), new)
    g = extract_features(base[0])
    assert (f.ball_visible, f.goal_visible, f.robot_visible) == (
        g.ball_visible, g.goal_visible, g.robot_visible)


def test_calibrate_command_refuses_overlapping_thresholds_and_writes_nothing(tmp_path, capsys):
    hsv, masks = _flat({"ball": (255, 102, 0), "goal": (255, 102, 0), "robot": (217, 26, 191)})
    paths = _save_frames(tmp_path, [cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)], [masks])
    out = tmp_path / "cal.json"
    assert main(["calibrate", *paths, "--masks", str(tmp_path / "m"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "refused" in err and "ball" in err and "goal" in err
    assert not out.exists()


def test_one_object_overlapping_the_base_calibration_is_refused(tmp_path, capsys):
    # a "goal" coloured like the base calibration's ball
    hsv, masks = _flat({"goal": (255, 102, 0)})
    paths = _save_frames(tmp_path, [cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)], [{}])
    mask = tmp_path / "goal.png"
    cv2.imwrite(str(mask), masks["goal"].astype(np.uint8) * 255)
    assert main(["calibrate", *paths, "--object", "goal", "--mask", str(mask)]) == 2
    assert "ball (base calibration)" in capsys.readouterr().err


@pytest.mark.parametrize("extra, match", [
    (["--object", "ball", "--mask", "A", "A"], "one --mask per image"),
    (["--masks", "M"], "no A-ball.png, A-goal.png or A-robot.png"),
    ([], "mark the objects"),
])
def test_calibrate_command_reports_bad_arguments(tmp_path, capsys, extra, match):
    p = tmp_path / "A.png"
    cv2.imwrite(str(p), np.zeros((20, 20, 3), np.uint8))
    (tmp_path / "M").mkdir()
    args = [a.replace("A", str(p)) if a == "A" else (str(tmp_path / "M") if a == "M" else a)
            for a in extra]
    assert main(["calibrate", str(p), *args]) == 2
    assert match in capsys.readouterr().err


def test_calibrate_command_reports_missing_inputs(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path / "missing.png"), "--object", "ball"]) == 2
    assert "cannot read image" in capsys.readouterr().err
    assert main(["calibrate", "--log", str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap" in capsys.readouterr().err


# --- the robot uses the calibration -----------------------------------------------------------
def _config(tmp_path, calibration: str):
    from robot.config import load_config

    text = open("configs/sim.toml").read() + f'\n[perception]\ncalibration = "{calibration}"\n'
    (tmp_path / "robot.toml").write_text(text)
    return load_config(tmp_path / "robot.toml")


def test_the_robot_loop_perceives_with_the_configured_calibration(tmp_path):
    from robot.assemble import perceiver

    img = next(im for im in _scene_with_masks() if extract_features(im).ball_visible)
    blind = default_calibration().replace(ball=(HsvRange(90, 91, 250, 255, 250, 255),))
    save_calibration(blind, tmp_path / "blind.json")  # a ball colour no pixel has
    cfg = _config(tmp_path, "blind.json")  # relative to the config file's folder
    assert cfg.perception.calibration == str(tmp_path / "blind.json")
    f = perceiver(cfg)(img)
    assert not f.ball_visible and f.goal_visible == extract_features(img).goal_visible


@pytest.mark.parametrize("content", [None, "{not json"])
def test_a_bad_calibration_in_the_robot_config_is_a_config_error(tmp_path, content):
    from hal.errors import ConfigError

    if content is not None:
        (tmp_path / "cal.json").write_text(content)
    with pytest.raises(ConfigError, match=r"\[perception\] calibration: .*cal\.json"):
        _config(tmp_path, "cal.json")

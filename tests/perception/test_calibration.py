"""Calibration files and proposing thresholds (``soccerbot calibrate``)."""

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
    propose_ranges,
    save_calibration,
)
from robot.cli import main
from sim.camera import DEFAULT_CAMERA
from tests.perception import scenes as S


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


def _scene_with_masks(n=6, seed=5):
    sc = S.sample_scenes(np.random.default_rng(seed), n)
    imgs = [S.synthetic_image(DEFAULT_CAMERA, sc, i) for i in range(n)]
    return imgs


def _shift_hue(img, dh):
    """The same scene with every hue rotated by dh (a camera whose colours differ)."""
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    hsv[..., 0] = (hsv[..., 0].astype(int) + dh) % 180
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def test_proposed_ranges_from_marked_images_recover_shifted_colours():
    imgs = [_shift_hue(im, 40) for im in _scene_with_masks()]
    ref = [extract_features(im) for im in _scene_with_masks()]
    hsvs = [cv2.cvtColor(im, cv2.COLOR_RGB2HSV) for im in imgs]
    cal = default_calibration()
    proposed = {}
    for name in ("ball", "goal", "robot"):
        # Mark the object with the default thresholds on the unshifted image (a labeller).
        masks = []
        for base in _scene_with_masks():
            hsv0 = cv2.cvtColor(base, cv2.COLOR_RGB2HSV)
            masks.append(np.any([cv2.inRange(hsv0, lo, hi) > 0 for lo, hi in cal.bounds(name)],
                                axis=0))
        proposed[name] = (propose_ranges(hsvs, masks),)
    new = cal.replace(**proposed)
    assert extract_features(imgs[0]).vector().tolist() != ref[0].vector().tolist()
    for im, r in zip(imgs, ref):
        np.testing.assert_allclose(extract_features(im, new).vector(), r.vector(), atol=0.02)


def test_dominant_colour_mode_finds_the_object_hue():
    img = np.zeros((60, 80, 3), np.uint8)
    img[:] = (40, 40, 40)
    img[10:50, 10:70] = (255, 102, 0)  # a close-up of the ball
    rng = propose_ranges([cv2.cvtColor(img, cv2.COLOR_RGB2HSV)], [None])
    assert rng.h_lo <= 12 <= rng.h_hi and rng.s_lo <= 255


def test_no_coloured_pixels_is_a_clear_error():
    grey = cv2.cvtColor(np.full((40, 40, 3), 128, np.uint8), cv2.COLOR_RGB2HSV)
    with pytest.raises(ValueError, match="no strongly coloured pixels"):
        propose_ranges([grey], [None])


def test_calibrate_command_writes_a_usable_calibration(tmp_path, capsys):
    imgs = _scene_with_masks(3)
    paths, mpaths = [], []
    cal = default_calibration()
    for i, im in enumerate(imgs):
        shifted = _shift_hue(im, 40)
        p = tmp_path / f"f{i}.png"
        cv2.imwrite(str(p), cv2.cvtColor(shifted, cv2.COLOR_RGB2BGR))
        hsv0 = cv2.cvtColor(im, cv2.COLOR_RGB2HSV)
        mask = np.any([cv2.inRange(hsv0, lo, hi) > 0 for lo, hi in cal.bounds("goal")], axis=0)
        m = tmp_path / f"f{i}-goal.png"
        cv2.imwrite(str(m), mask.astype(np.uint8) * 255)
        paths.append(str(p))
        mpaths.append(str(m))
    out = tmp_path / "cal.json"
    code = main(["calibrate", *paths, "--object", "goal", "--mask", *mpaths, "--out", str(out)])
    assert code == 0
    err = capsys.readouterr().err
    assert "captures" in err and "wrote" in err
    new = load_calibration(out)
    assert new.ball == cal.ball and new.goal != cal.goal
    f = extract_features(_shift_hue(imgs[0], 40), new)
    assert f.goal_visible == extract_features(imgs[0]).goal_visible


def test_calibrate_command_reports_bad_arguments(tmp_path, capsys):
    p = tmp_path / "a.png"
    cv2.imwrite(str(p), np.zeros((20, 20, 3), np.uint8))
    assert main(["calibrate", str(p), "--object", "ball", "--mask", str(p), str(p)]) == 2
    assert "one --mask per image" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path / "missing.png"), "--object", "ball"]) == 2

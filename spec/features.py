"""The 20 image features the learner observes: their layout, normalisation and out-of-view rule.

The analytic projection (:mod:`sim.projection`, what the fast simulator trains on) computes
them from poses, perception (:mod:`perception.features`) measures them from pixels, and the
estimators, the policy, the logs and the replay cut the vector into its objects with
:data:`FEATURE_SLICES`. This module is their one definition.

Layout: three objects, in this order, concatenated into one vector of :data:`FEATURE_DIM`:
    * ``ball`` (4): ``area, x, y, radius``: the sphere's silhouette is an ellipse; ``area`` is
      its full area, ``(x, y)`` its centre, ``radius = sqrt(a * b) / W`` (geometric mean of
      its semi-axes, pixels, so ``area = pi * radius**2 * W / H``). The features describe the
      WHOLE ellipse, also when the image border or the keeper cuts it.
    * ``goal`` (11): ``area, x, y, tl_x, tl_y, tr_x, tr_y, br_x, br_y, bl_x, bl_y``: the goal
      mouth quadrilateral clipped to the image; ``area`` and centroid of that clipped polygon;
      the "corners" are the clipped polygon's extreme vertices in the four diagonal directions
      of the normalised image (top-left = ``argmin(x + y)``, top-right = ``argmax(x - y)``,
      bottom-right = ``argmax(x + y)``, bottom-left = ``argmin(x - y)``).
    * ``keeper`` (5): ``area, x, y, width, height``: the goalkeeper's chassis silhouette
      clipped to the image: area, centroid, axis-aligned bounding box width / W and height / H.

Normalisation (resolution independent for a fixed field of view): image coordinates
``(u, v)`` in pixels (u right, v down, image ``[0, W] x [0, H]``) become
``x = (u - W/2) / (W/2)``, ``y = (v - H/2) / (H/2)``, so the image spans ``[-1, 1]^2``; areas
are fractions of ``W * H``, lengths along u fractions of ``W``, along v fractions of ``H``.

Out of view (stateless; memory such as "lost to the left" belongs to the learner): an object
that is not visible has the all-zero vector, a visible one has ``area > 0``
(:func:`visible`). The goal and the keeper count as visible from :data:`MIN_AREA_FRAC` of the
image on; the ball when the centre of its ellipse is in the image and not behind the keeper.

Some file formats older than this module name the keeper's block ``robot`` (the colour
calibration's object names and mask files, the ``/perception/features`` log records); they
keep that name so that existing files stay readable.
"""

from __future__ import annotations

import numpy as np

#: The three objects in feature order.
OBJECTS: tuple[str, ...] = ("ball", "goal", "keeper")
#: Each object's field names, in order.
FIELDS: dict[str, tuple[str, ...]] = {
    "ball": ("area", "x", "y", "radius"),
    "goal": ("area", "x", "y", "tl_x", "tl_y", "tr_x", "tr_y", "br_x", "br_y", "bl_x", "bl_y"),
    "keeper": ("area", "x", "y", "width", "height"),
}
BALL_FIELDS = FIELDS["ball"]
GOAL_FIELDS = FIELDS["goal"]
KEEPER_FIELDS = FIELDS["keeper"]
#: Each object's number of features.
FEATURE_SIZES: dict[str, int] = {obj: len(FIELDS[obj]) for obj in OBJECTS}


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for obj in OBJECTS:
        out[obj] = slice(start, start + FEATURE_SIZES[obj])
        start += FEATURE_SIZES[obj]
    return out


#: Each object's block of the feature vector: ball [0:4], goal [4:15], keeper [15:20].
FEATURE_SLICES: dict[str, slice] = _slices()
#: Length of the whole feature vector.
FEATURE_DIM: int = sum(FEATURE_SIZES.values())
#: The goal and the keeper count as visible from this fraction of the image area on (20 px at
#: 320x240).
MIN_AREA_FRAC = 20.0 / (320 * 240)


def visible(block: np.ndarray) -> np.ndarray:
    """The out-of-view rule: an object's block is visible unless it is all zero.

    Args:
        block: one object's features, shape (..., size).

    Returns:
        bool array of shape ``block.shape[:-1]``.
    """
    return np.any(np.asarray(block) != 0.0, axis=-1)


__all__ = ["BALL_FIELDS", "FEATURE_DIM", "FEATURE_SIZES", "FEATURE_SLICES", "FIELDS",
           "GOAL_FIELDS", "KEEPER_FIELDS", "MIN_AREA_FRAC", "OBJECTS", "visible"]

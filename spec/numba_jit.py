"""The one way the stack compiles its numba kernels (the simulators' projection and physics,
the learner's per-step pipeline, perception's ball fit)."""

from __future__ import annotations

import numba


def jit(func):
    """``numba.njit(cache=True)``, or without the on-disk cache where none is writable."""
    try:
        return numba.njit(cache=True, fastmath=False, nogil=True)(func)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return numba.njit(cache=False, fastmath=False, nogil=True)(func)

"""Fixtures of the MAVLink link tests: a key file and a running signed link on loopback."""

from __future__ import annotations

import pytest

from robot.testing import start_link, write_key


@pytest.fixture
def key(tmp_path):
    """``tmp_path/mavlink.key`` (mode 600) holding ``robot.testing.PASS``."""
    return write_key(tmp_path)


@pytest.fixture
def logs():
    """The lines the link reports to its log."""
    return []


@pytest.fixture
def link(key, logs):
    """A signed link listening on a free loopback port (``link.port``)."""
    ln = start_link(key, log=logs.append)
    yield ln
    ln.close()

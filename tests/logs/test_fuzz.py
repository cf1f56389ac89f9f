"""Damaged files give a clear LogError (or, for recover, everything before the damage).

1,200 small files: truncated at every kind of place, zero-length, random bytes (with and
without a valid magic), and bit-flipped. No case may hang, crash or raise anything but a
:class:`~logs.errors.LogError`.
"""

from __future__ import annotations

import numpy as np
import pytest

from logs.errors import LogDecodeError, LogError
from logs.info import file_info
from logs.reader import MAGIC, read_messages, read_metadata
from logs.recorder import RecorderConfig
from logs.recover import recover
from tests.logs.conftest import ROOMY, record, sample_messages

N_TRUNCATED, N_RANDOM, N_FLIPPED = 350, 300, 550


def _mutations(base: bytes, rng: np.random.Generator):
    yield "zero-length", b""
    for i in range(N_TRUNCATED):
        yield f"truncated-{i}", base[: int(rng.integers(0, len(base)))]
    for i in range(N_RANDOM):
        body = rng.bytes(int(rng.integers(1, 3000)))
        if i % 3 == 1:
            body = MAGIC + body
        elif i % 3 == 2:
            body = MAGIC + body + MAGIC
        yield f"random-{i}", body
    for i in range(N_FLIPPED):
        data = bytearray(base)
        for _ in range(int(rng.integers(1, 9))):
            pos = int(rng.integers(0, len(data)))
            data[pos] ^= 1 << int(rng.integers(0, 8))
        yield f"flipped-{i}", bytes(data)


def _attempt(fn, path):
    try:
        return fn()
    except LogError as err:
        text = str(err)
        assert text and (path.name in text or isinstance(err, LogDecodeError)), text
        return None


def _keys(path, seeking=False):
    return [(m.topic, m.stamp_ns, m.value) for m in read_messages(path, seeking=seeking,
                                                                    raw=True)]


@pytest.mark.timeout(240)
def test_fuzzed_files_give_clear_errors_and_recover_keeps_a_prefix(tmp_path):
    base_path = tmp_path / "base.mcap"
    record(base_path, sample_messages(n=6), RecorderConfig(chunk_bytes=1500, **ROOMY))
    base = base_path.read_bytes()
    original = _keys(base_path)
    assert len(base) < 40_000 and len(original) > 50
    rng = np.random.default_rng(1234)
    path, fixed = tmp_path / "case.mcap", tmp_path / "fixed.mcap"
    cases = kept = 0
    for _name, data in _mutations(base, rng):
        path.write_bytes(data)
        cases += 1
        _attempt(lambda: list(read_messages(path, seeking=True)), path)
        _attempt(lambda: list(read_messages(path, seeking=False)), path)
        _attempt(lambda: file_info(path), path)
        _attempt(lambda: read_metadata(path), path)
        report = _attempt(lambda: recover(path, fixed), path)
        if report is None:
            continue
        got = _keys(fixed)  # a recovered file always reads cleanly, with both readers
        assert got == _keys(fixed, seeking=True)
        assert got == original[: len(got)], f"{_name}: recovered messages are not a prefix"
        assert file_info(fixed).messages == len(got)
        kept += len(got)
    assert cases == 1 + N_TRUNCATED + N_RANDOM + N_FLIPPED >= 1000
    assert kept > 0  # recover did keep data before the damage in many cases

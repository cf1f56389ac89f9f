"""``--record`` never loses a log: a new file per run, existing files refused, a killed run's
file recovered at the next start, and the retention rule."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from logs import read_messages
from logs.files import (
    apply_retention,
    recovered_path,
    resolve_target,
    template_glob,
    unfinished_logs,
)
from logs.recorder import Recorder
from robot.cli import main
from tests.robot.run_child import FAKE_WALL, RunChild

ROOT = Path(__file__).resolve().parents[2]
TEMPLATE = "run-{start:%Y%m%dT%H%M%S}.mcap"


@pytest.fixture
def fake_config(tmp_path) -> Path:
    path = tmp_path / "fake.toml"
    path.write_text(FAKE_WALL)
    return path


def _run(config: Path, *args: str) -> int:
    return main(["run", "--config", str(config), "--duration", "0.3", *args])


def _readable(path: Path) -> int:
    return sum(1 for _ in read_messages(path, raw=True))


@pytest.mark.parametrize("target", ["logs/", f"logs/{TEMPLATE}"], ids=["folder", "template"])
def test_two_runs_with_the_same_record_target_keep_both_logs(fake_config, tmp_path, target,
                                                              capsys):
    record = f"{tmp_path}/{target}"  # a trailing "/" says "folder"
    assert _run(fake_config, "--record", record) == 0
    assert _run(fake_config, "--record", record) == 0  # within the same second, often
    logs = sorted((tmp_path / "logs").glob("*.mcap"))
    assert len(logs) == 2, logs
    assert all(_readable(p) > 0 for p in logs)
    out = capsys.readouterr().out
    assert all(f"recording to {p}" in out for p in logs)


def test_an_existing_record_file_is_refused_in_one_line_unless_overwrite(fake_config, tmp_path,
                                                                          capsys):
    log = tmp_path / "run.mcap"
    assert _run(fake_config, "--record", str(log)) == 0
    first = log.read_bytes()
    capsys.readouterr()
    assert _run(fake_config, "--record", str(log)) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "exists" in err and "--overwrite" in err and "template" in err
    assert log.read_bytes() == first  # nothing lost
    assert _run(fake_config, "--record", str(log), "--overwrite") == 0
    assert log.read_bytes() != first and _readable(log) > 0


def test_a_bad_record_template_is_a_one_line_error(fake_config, tmp_path, capsys):
    assert _run(fake_config, "--record", str(tmp_path / "run-{stop}.mcap")) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "{start}" in err


def test_a_sigkilled_run_then_a_restart_leaves_the_first_log_recoverable(fake_config,
                                                                          tmp_path):
    folder = tmp_path / "logs"
    record = str(folder / TEMPLATE)
    child = RunChild("--config", str(fake_config), "--record", record)
    child.wait_running()
    time.sleep(2.0)  # a few chunks reach the disk (one every 0.8 s)
    child.signal(signal.SIGKILL)
    (killed,) = folder.glob("*.mcap")
    assert unfinished_logs(folder, template_glob(TEMPLATE)) == [killed]
    result = subprocess.run([sys.executable, "-m", "robot", "run", "--config",
                             str(fake_config), "--record", record, "--duration", "0.3"],
                            cwd=ROOT, capture_output=True, text=True, timeout=60,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert result.returncode == 0, result.stdout + result.stderr
    fixed = recovered_path(killed)
    assert f"unfinished log {killed}" in result.stdout and str(fixed) in result.stdout
    assert killed.exists()  # the original is kept
    assert _readable(fixed) > 30  # ~2 s of the killed run
    assert len(list(folder.glob("*.mcap"))) == 3  # killed, recovered, the restart's own
    assert unfinished_logs(folder, template_glob(TEMPLATE)) == []


def test_a_file_being_written_is_not_taken_for_a_killed_runs(tmp_path):
    target = resolve_target(tmp_path / TEMPLATE)
    rec = Recorder(target.path)
    try:
        assert unfinished_logs(tmp_path, target.pattern) == []  # no end marker, but locked
    finally:
        rec.finish()
    assert unfinished_logs(tmp_path, target.pattern) == []  # finished


def test_retention_keeps_the_newest_files_and_gib_never_the_current_one(tmp_path):
    names = [f"run-2024010{i}T000000.mcap" for i in range(1, 7)]
    for i, name in enumerate(names):
        p = tmp_path / name
        p.write_bytes(b"x" * 1000 * (i + 1))
        os.utime(p, ns=(i * 10**9, i * 10**9))  # oldest first
    (tmp_path / "notes.txt").write_text("not a log")
    pattern = template_glob(TEMPLATE)
    current = tmp_path / names[0]  # the oldest, but being written: never deleted
    gone = apply_retention(tmp_path, pattern, keep_files=3, protect=(current,))
    assert [p.name for p in gone] == names[1:3]  # oldest first
    left = sorted(p.name for p in tmp_path.glob(pattern))
    assert left == [names[0], *names[3:]]
    # newest 10 kB: 6000 + 5000 bytes pass it, so only the newest file stays (+ current)
    gone = apply_retention(tmp_path, pattern, keep_gib=10_000 / 2**30, protect=(current,))
    assert [p.name for p in gone] == [names[3], names[4]]
    assert (tmp_path / "notes.txt").exists()


def test_the_shipped_unit_records_to_a_template_with_a_retention_rule(tmp_path):
    import datetime

    unit = (ROOT / "deploy" / "soccerbot.service").read_text()
    (line,) = [x for x in unit.splitlines() if x.startswith("ExecStart=")]
    args = line.split()
    record = Path(args[args.index("--record") + 1].replace("%%", "%"))  # systemd's escape
    start = datetime.datetime(2025, 3, 4, 5, 6, 7)
    target = resolve_target(tmp_path / record.name, start)
    assert target.templated and target.path.name == "run-20250304T050607.mcap"
    assert int(args[args.index("--keep-files") + 1]) > 0
    assert float(args[args.index("--keep-gib") + 1]) > 0


def test_the_shipped_unit_gives_numba_a_cache_its_user_can_write():
    unit = (ROOT / "deploy" / "soccerbot.service").read_text().splitlines()
    (cache,) = [x.split("=", 1)[1] for x in unit if x.startswith("CacheDirectory=")]
    (env,) = [x.split("=", 1)[1] for x in unit if x.startswith("Environment=NUMBA_CACHE_DIR")]
    # systemd creates /var/cache/<CacheDirectory> owned by the unit's User
    assert Path(env.split("=", 1)[1]).is_relative_to(Path("/var/cache") / cache)


def test_a_config_record_folder_keeps_its_trailing_separator(tmp_path):
    from robot.config import load_config

    path = tmp_path / "c.toml"
    path.write_text(FAKE_WALL.replace('floor_s = 0', 'floor_s = 0\nrecord = "logs/"'))
    assert load_config(path).run.record == f"{tmp_path}/logs/"

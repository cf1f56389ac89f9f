"""The robot's install: the package without extras, in a fresh virtual environment.

pip installs the project and its runtime dependencies from the package index (its cache makes
a second run quick), so this is what ``pip install .`` on the robot's computer gets: the
onboard loop and the robot's commands work, and no training, plotting or simulator package
is there.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: What the robot's computer must not get from ``pip install .``.
NOT_INSTALLED = ("matplotlib", "gymnasium", "pybullet", "ray", "pytest", "experiments", "tests")

CHECK = f"""
import importlib.util
import robot.assemble, robot.loop, robot.safety, robot.telemetry, hal.can_drive
import learning.controller, perception, logs, spec
present = [m for m in {NOT_INSTALLED!r} if importlib.util.find_spec(m) is not None]
assert not present, f"installed without extras, yet importable: {{present}}"
print("loop imports ok")
"""


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_install_without_extras_runs_the_robot_commands_and_holds_no_training_tools(tmp_path):
    # a copy of the project's own files: pip's build leaves nothing in the checkout, and
    # nothing a build of the checkout left (build/, *.egg-info) gets into this install
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", ".pytest_cache", ".ruff_cache",
        ".hypothesis", "results", "experiments", "tests", "benchmarks", "demo-output", "runs"))
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    install = subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(src)],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=840)
    assert install.returncode == 0, install.stdout + install.stderr
    check = subprocess.run([str(py), "-c", CHECK], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=120)
    assert check.returncode == 0 and "loop imports ok" in check.stdout, check.stderr
    for command in ("can-check", "run"):
        out = subprocess.run([str(env_dir / "bin" / "soccerbot"), command, "--help"],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert f"usage: soccerbot {command}" in out.stdout
    # a command that needs a training tool says which extra to install, in one line
    out = subprocess.run([str(py), "-c", "from robot.cli import missing_extra as m; "
                          "print(m(ModuleNotFoundError(name='matplotlib')))"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert "pip install 'soccerbot[train]'" in out.stdout, out.stderr

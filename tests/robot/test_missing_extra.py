"""Without the ``sim`` extra, every command that needs pybullet says which extra to install.

The missing package is the one fake here: a ``sitecustomize`` on ``PYTHONPATH`` makes every
import of pybullet fail as it fails where pybullet is not installed, in the command's process
and in any child process it starts.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NO_PYBULLET = '''
import sys

class _NotInstalled:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pybullet", "pybullet_data", "pybullet_utils"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, _NotInstalled())
'''


@pytest.mark.parametrize("args", [
    ["run", "--config", "configs/sim.toml"],
    ["run", "--config", "configs/sim-can.toml"],
    ["run", "--config", "configs/sim-can-wall.toml"],
    ["run", "--config", "configs/sim-gcs.toml"],
    ["demo", "--loop-trials", "1", "--trials", "100", "--out", "{tmp}/demo"],
    ["sim", "--trials", "1"],
], ids=lambda a: " ".join(a[:3]))
def test_command_needing_pybullet_names_the_sim_extra_in_one_line(tmp_path, args):
    (tmp_path / "sitecustomize.py").write_text(NO_PYBULLET)
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT}")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = subprocess.run([sys.executable, "-m", "robot", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert "pybullet" in lines[0] and "pip install 'soccerbot[sim]'" in lines[0], lines[0]

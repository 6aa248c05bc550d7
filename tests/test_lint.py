"""The code base stays ruff-clean (rules in pyproject.toml)."""

import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_ruff_clean():
  ruff = shutil.which("ruff") or os.path.join(os.path.dirname(sys.executable), "ruff")
  if not os.path.exists(ruff):
    pytest.skip("ruff is not installed (pip install -e '.[dev]')")
  r = subprocess.run([ruff, "check", ROOT], capture_output=True, text=True)
  assert r.returncode == 0, r.stdout + r.stderr

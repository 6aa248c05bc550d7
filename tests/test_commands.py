"""The installed console scripts run the same commands as train.py and eval.py."""

import os
import subprocess
import sys
from importlib import metadata

import pytest

SCRIPTS = {"mjx-capture-train": "mjx_capture.commands.train:run",
           "mjx-capture-eval": "mjx_capture.commands.evaluate:run"}


def test_console_scripts_are_declared():
  found = {e.name: e.value for e in metadata.entry_points(group="console_scripts") if e.name in SCRIPTS}
  assert found == SCRIPTS


@pytest.mark.parametrize("name, flag", [("mjx-capture-train", "--num_envs"), ("mjx-capture-eval", "--policy")])
def test_console_script_help_and_refusal(name, flag):
  exe = os.path.join(os.path.dirname(sys.executable), name)
  if not os.path.exists(exe):
    pytest.skip(f"{name} is not installed beside {sys.executable} (pip install -e .)")
  r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
  assert r.returncode == 0 and flag in r.stdout
  r = subprocess.run([exe, "--no_such_flag=1"], capture_output=True, text=True, timeout=120)
  assert r.returncode == 2 and "no_such_flag" in r.stderr and len(r.stderr.strip().splitlines()) == 1

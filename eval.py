"""Evaluate an exported policy: `python eval.py --policy runs/<run>/policy_best` (see --help).

The command lives in mjx_capture/commands/evaluate.py (also installed as `mjx-capture-eval`).
"""

from mjx_capture.commands.evaluate import run

if __name__ == "__main__":
  run()

"""Train a soft-capture agent: `python train.py --tactile=true --num_envs=512` (see --help).

The command lives in mjx_capture/commands/train.py (also installed as `mjx-capture-train`).
"""

from mjx_capture.commands.train import run

if __name__ == "__main__":
  run()

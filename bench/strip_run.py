"""A run folder's newest checkpoint written again without its replay and envs' state, in place:

  python bench/strip_run.py --run=DIR

what TrainConfig.checkpoint_buffer=False writes (mjx_capture/training/portable.py), for a copy of a
run that kept full checkpoints, to carry it to another machine (bench/pack_run.sh with STRIP=1
stages such a copy). A checkpoint that already leaves them out is left as it is. Its config.json
is kept: the resume runs with the run's own flags, refills once, and writes full checkpoints again.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import flags  # noqa: E402

from mjx_capture import cli  # noqa: E402

FLAGS = flags.FLAGS
PROG = "strip_run.py"


def define_flags() -> None:
  flags.DEFINE_string("run", None, "The run folder (a copy: its newest checkpoint is rewritten).")
  cli.define_compile_cache_flag()  # the run's start-state program, compiled by its train.py, is found there


def main() -> int:
  if not FLAGS.run:
    raise ValueError("--run is required (see --help)")
  from mjx_capture import compile_cache
  from mjx_capture.training import portable

  compile_cache.enable(FLAGS.compile_cache)

  step, rewritten = portable.strip_newest(FLAGS.run)
  print(f"checkpoint {step} of {FLAGS.run} " + ("written without its replay and envs' state" if rewritten
                                              else "already leaves out its replay and envs' state: kept"))
  return 0


def run(argv=None) -> None:
  cli.quiet_mjx_import()  # before the loop's import pulls MJX in, which prints its Warp lines otherwise
  from mjx_capture.training.loop import REFUSALS

  cli.run_command(argv, PROG, __doc__, define_flags, main, (*REFUSALS, ValueError, OSError), end_at_once=True)


if __name__ == "__main__":
  run()

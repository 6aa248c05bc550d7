"""Write a blind-arm policy as the non-tactile policy it is.

  python -m mjx_capture.commands.blind_policy --policy=runs/study/seed4/policy_best --out=policies/no_tactile \\
      --episodes=2000 --seed=0

A seed of `--blind_touch_seeds` trains the tactile network with its touch input held at 0; this
drops that input (mjx_capture/blind_policy.py), so the policy reads the 39-D non-tactile
observation and acts exactly as before. With --episodes it is scored on eval.py's episodes of
--seed and the summary kept in its policy.json. Also installed as `mjx-capture-blind-policy`.
"""

from __future__ import annotations

import shlex

from absl import flags

from mjx_capture import cli

FLAGS = flags.FLAGS
PROG = "blind_policy"


def define_flags() -> None:
  """The command's flags (idempotent: tests import this module)."""
  if "out" in FLAGS:
    return
  flags.DEFINE_string("policy", None, "The blind-arm policy folder (policy.json with touch_input_gain 0).")
  flags.DEFINE_string("out", None, "The folder to write the non-tactile policy to (new, or a policy folder "
                      "it replaces).")
  flags.DEFINE_integer("episodes", 0, "Score the written policy on this many episodes (eval.py's; 0: not scored).")
  flags.DEFINE_integer("seed", 0, "Seed of the scoring episodes' randomisation.")


def main() -> int:
  cli.quiet_mjx_import()
  from mjx_capture import blind_policy
  from mjx_capture.training import evaluation

  if not FLAGS.policy or not FLAGS.out:
    raise ValueError("--policy and --out are required (see --help)")
  command = " ".join(["python -m mjx_capture.commands.blind_policy",
                      *(f"--{k}={shlex.quote(str(getattr(FLAGS, k)))}" for k in ("policy", "out", "episodes", "seed"))])
  meta = blind_policy.convert(FLAGS.policy, FLAGS.out, FLAGS.episodes, FLAGS.seed, command=command)
  line = f"wrote {FLAGS.out}: the {meta['obs_size']}-D non-tactile policy of {FLAGS.policy}"
  if "eval" in meta:
    s = meta["eval"]
    line += (f"; success {s['success_rate']:.3f} ({evaluation.ci_text(s)}) "
             f"over {s['episodes']} episodes (seed {FLAGS.seed}), clean captures {s['clean_success_rate']:.3f}")
  print(line)
  return 0


def run(argv=None) -> None:
  """The command: `python -m mjx_capture.commands.blind_policy ...` and `mjx-capture-blind-policy`."""
  from mjx_capture.training.checkpoint import CheckpointError

  cli.run_command(argv, PROG, __doc__, define_flags, main, (CheckpointError, ValueError, OSError))


if __name__ == "__main__":
  run()

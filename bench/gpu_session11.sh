#!/usr/bin/env bash
# Session 11's device call: issue 15's C51 critic beside the plain `gpu_nstep` preset (3 tactile
# seeds each, one program after the other, the same wall-clock budget), then, if time is left,
# issue 18's flat optimizer against per-leaf Adam in the learner alone (each its own process).
#   carry: [".whl"];  command: SECS=160 bash bench/gpu_session11.sh
# Comes back: $OUT/results.csv, $OUT/log.txt, $OUT/runs.tar.gz (bench/gpu_levers.sh's files).
set -uo pipefail
SECS=${SECS:-160}
PRESET=gpu_nstep SEEDS=3 FINAL=1000 bash "$(dirname "$0")/gpu_levers.sh" "c51:$SECS:--critic_atoms=101" "base:$SECS:"
source "$(dirname "$0")/gpu_lib.sh"  # after the levers: its clock starts now
BUDGET=${UR_BUDGET:-90}
UR="python3 bench/update_rate.py --out $CSV --updates 256 --repeats 5 --batch_sizes 1024,4096 --agent_set=network_precision=\"default\""
run 40 $UR --tag tf32_per_leaf
run 40 $UR --agent_set=flat_optimizer=true --tag tf32_flat
echo "done at $(( $(date +%s) - T0 )) s after the levers" | tee -a "$LOG"

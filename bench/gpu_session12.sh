#!/usr/bin/env bash
# Session 12's short device call (issue 18), each benchmark its own process, one after another:
# the time from launch to the first evaluation of the `gpu` preset with the evaluation compiled
# ahead (in a background thread, train.py's default) and without (--compile_ahead=false), cache
# off; then flat vs per-leaf Adam in the learner alone (TF32 networks, batch 1024 and 4096).
#   carry: [".whl"];  command: BUDGET=400 bash bench/gpu_session12.sh
# Comes back: $OUT/results.csv, $OUT/log.txt.
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
CT="python3 bench/compile_time.py --preset gpu --until eval --caches off --out $CSV"
run 90 $CT --extra=--eval_every=12800 --tag ahead_on
run 90 $CT --extra=--eval_every=12800,--compile_ahead=false --tag ahead_off
UR="python3 bench/update_rate.py --out $CSV --updates 256 --repeats 5 --batch_sizes 1024,4096 --agent_set=network_precision=\"default\""
run 40 $UR --tag tf32_per_leaf
run 40 $UR --agent_set=flat_optimizer=true --tag tf32_flat
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

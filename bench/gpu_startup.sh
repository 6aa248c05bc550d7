#!/usr/bin/env bash
# Issue 18's second device call (short: what device time was left): start-up of train.py
# --preset=gpu with the compilation cache off / cold / warm, then the paper preset's trainer at
# 512 envs, new code then old (old_tree/ as in bench/gpu_learner_speed.sh).
#   carry: [".whl", "old_tree"];  command: BUDGET=280 bash bench/gpu_startup.sh
set -uo pipefail
export XLA_PYTHON_CLIENT_PREALLOCATE=false RUN_MARGIN_S=3 BUDGET=${BUDGET:-280}
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
run 100 python3 bench/compile_time.py --preset gpu --out $CSV
TT="bench/train_throughput.py --out $CSV --bare_env=false --chunks 3 --num_envs 512 --preset paper --iters 20"
run 50 python3 $TT --tag new_code
run 50 python3 old_tree/$TT --tag old_code
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

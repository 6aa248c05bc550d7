#!/usr/bin/env bash
# What several seeds in one program cost the `paper` preset (issue 18's "three seeds where device
# time allows" at the paper's 20M steps): bench/train_throughput.py at 512 envs with 1, 3 and 6
# seeds vmapped (train.py --seeds), each its own process one after another, TF32 networks and
# observation normalisation as session 46's 20M run. A 20M-step run of S seeds fits a session's
# device time (about 1,300 s of training in three full calls when no start is refused: session
# 45's first two calls trained 9.11M and 10.45M steps in 501 and 511 s) only if the per-seed rate
# is >= 15.5k.
#   carry: [".whl"];  command: BUDGET=300 bash bench/gpu_paper_seeds.sh
# Comes back: $OUT/log.txt, $OUT/results.csv (rows train_throughput/paper[/seedsS]/tf32_obsnorm).
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
for s in ${SEEDS_LIST:-1 3 6}; do
  run 60 python3 bench/train_throughput.py --preset=paper --num_envs=512 --seeds="$s" --iters=50 --chunks=5 \
    --bare_env=false --agent_set=network_precision='"default"' --agent_set=obs_norm=true --tag=tf32_obsnorm --out="$CSV"
done
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

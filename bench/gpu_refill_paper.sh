#!/usr/bin/env bash
# What a bufferless resume costs the paper preset (issue 18, before three seeds at 20M rely on it
# across sessions): bench/refill_cost.py at the paper preset, 3 seeds in one program, 512 envs,
# TF32 networks, no touch (the raw-observation arm whose critic stays calm: session 47), split at
# 1.5M steps (the 1M ring full) and resumed both ways to 2.5M. About 470 s at session 46's 3-seed
# rate (H200, 12.9k env steps/s per seed): three starts, the strip and six held-out evaluations
# of 1000 episodes included. Session 47 measured the `cpu` preset on the CPU:
# results/refill_cost_cpu_session47/.
#   carry: [".whl"];  command: BUDGET=570 bash bench/gpu_refill_paper.sh
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
run 300 python3 bench/refill_cost.py --preset=paper --tactile=false --seeds=3 --split_steps=1500000 \
  --total_steps=2500000 --heldout_episodes=1000 --extra=--num_envs=512 --extra=--network_precision=default \
  --keep="$OUT/refill" --out="$CSV"
# A call brings back 8 files at most: the kept runs' files come as one archive.
[[ -d $OUT/refill ]] && tar -czf "$OUT/refill.tar.gz" -C "$OUT" refill && rm -rf "$OUT/refill"
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

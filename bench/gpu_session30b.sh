#!/usr/bin/env bash
# Prepared in session 30, run in session 32 (call 1, bench/RESULTS.md): issue 18, each benchmark its own process, one after another:
# the `gpu` preset's steady state (256 envs, batch 1024, UTD 1/16, obs-norm, LayerNorm critics,
# fp32 networks) beside brax's SAC at the same settings (bench/brax_peer.py, a short run: its
# median train step rate); then time to success from launch for 3 more seeds of `gpu_demo`
# (--seed=10), 115 s cold and 60 s warm, 1000 held-out episodes.
#   carry: [".whl"];  command: BUDGET=540 bash bench/gpu_session30b.sh
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
run 90 python3 bench/train_throughput.py --preset gpu --num_envs 256 --iters 50 --chunks 5 --bare_env=false --out "$CSV"
run 150 python3 bench/brax_peer.py --num_envs=256 --batch_size=1024 --utd=0.0625 --obs_norm=true \
  --critic_layer_norm=true --learning_starts=10000 --total_steps=800000 --num_evals=2 --eval_episodes=64 \
  --out="$OUT/brax"
run 250 python3 bench/time_to_success.py --preset gpu_demo --seeds 3 --budgets cold:115,warm:60 \
  --heldout_episodes 1000 --extra=--seed=10 --tag seed10 --keep "$OUT/tts" --out "$CSV"
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

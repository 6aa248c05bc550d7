#!/usr/bin/env bash
# Session 32, issue 18, each benchmark its own process, one after another: the `gpu` preset's
# steady state (256 envs, batch 1024, UTD 1/16, obs-norm, LayerNorm critics) beside brax's SAC at
# the same settings, with 6 evaluation points so that its training epochs after the first (which
# holds brax's compile) give a steady-state rate (session 32's first call had 2: one epoch, compile
# included); then brax at MuJoCo Playground's own SAC settings for DM Control tasks (128 envs,
# batch 512, 8 updates per step = UTD 1/16, lr 1e-3, min replay 8192, 4M replay, obs-norm,
# LayerNorm critics), its curve scored with our evaluator for wall-clock to success.
#   carry: [".whl"];  command: BUDGET=575 bash bench/gpu_session32.sh
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
run 90 python3 bench/train_throughput.py --preset gpu --num_envs 256 --iters 50 --chunks 5 --bare_env=false --out "$CSV"
run 190 python3 bench/brax_peer.py --num_envs=256 --batch_size=1024 --utd=0.0625 --obs_norm=true \
  --critic_layer_norm=true --learning_starts=10000 --total_steps=1500000 --num_evals=6 --eval_episodes=64 \
  --out="$OUT/brax_same"
run 200 python3 bench/brax_peer.py --num_envs=128 --batch_size=512 --utd=0.0625 --learning_rate=0.001 \
  --obs_norm=true --critic_layer_norm=true --learning_starts=8192 --buffer_size=4194304 --total_steps=2000000 \
  --num_evals=5 --eval_episodes=256 --out="$OUT/brax_playground"
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

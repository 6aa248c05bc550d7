#!/usr/bin/env bash
# Prepared for the session after 32 (issue 18): the side-by-side call that session 32's third call
# was cut off in. Ours at the `gpu_demo` preset (one seed, tactile, evaluated every 250k steps on
# 256 episodes) and brax's SAC at MuJoCo Playground's own SAC settings for DM Control tasks (128
# envs, batch 512, UTD 1/16, lr 1e-3, min replay 8192, 4M replay, obs-norm, LayerNorm critics;
# session 32: 0.859 at 2M steps and still climbing, so 2.5M here), each its own process, one after
# the other, then bench/peer_compare.py: wall-clock from each trainer's start to success 0.5, 0.8
# and 0.9 by our evaluator on the same episodes.
#   carry: [".whl"] (with flatbuffers);  command: CALL_BUDGET_S=570 bash bench/gpu_session33.sh
# Expected on one H100: ours ~200 s (150 s of training, compile and the final evaluation), brax
# ~230 s, installs ~60 s.
set -uo pipefail
cd "$(dirname "$0")/.."
exec bash bench/gpu_call.sh \
  "run:ours_gpudemo:150:--preset=gpu_demo,--tactile=true,--eval_every=250000,--eval_episodes=256,--checkpoint_every=0,--progress=false" \
  "brax:brax_playground:2500000:--num_envs=128,--batch_size=512,--utd=0.0625,--learning_rate=0.001,--obs_norm=true,--critic_layer_norm=true,--learning_starts=8192,--buffer_size=4194304,--num_evals=6,--eval_episodes=256" \
  "compare:brax_playground:ours_gpudemo"

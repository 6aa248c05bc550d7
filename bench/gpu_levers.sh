#!/usr/bin/env bash
# Issue 15 on one device call: the tactile agent, 3 seeds per program (vmapped), the `gpu` preset
# with one lever each, one program after another under the same wall-clock budget, every seed's
# best policy scored on 1000 held-out episodes.
#   carry: [".whl"];  command: bash bench/gpu_levers.sh NAME:SECONDS:--agent_set=k=v[;--more=flags] ...
#   e.g. bash bench/gpu_levers.sh "gamma995:240:--agent_set=gamma=0.995"
# PRESET (gpu), STEPS (50M: the SECONDS budget ends it), SEEDS (3), BLIND (0: seeds of the blind
# arm, the last ones) and FINAL (1000 held-out episodes) change the program. Issue 16's screen
# (docs/science.md): both arms side by side at a fixed budget, one regime per stage, e.g.
#   PRESET=gpu_horizon STEPS=7000000 SEEDS=6 BLIND=3 FINAL=2000 bash bench/gpu_levers.sh \
#     "bias2cm:560:--env_set=randomization.obs_target_pos_bias=0.02"
# Comes back: $OUT/results.csv (rows), $OUT/log.txt, $OUT/runs.tar.gz (eval.csv, final.json,
# config.json and the seeds' best policies of every variant).
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"
mkdir -p /tmp/runs
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
pack() { (cd /tmp/runs && tar czf "$OUT/.runs.tmp" --exclude=checkpoints --exclude='events.*' . 2>/dev/null \
          && mv "$OUT/.runs.tmp" "$OUT/runs.tar.gz"); }
(while sleep 20; do pack; done) & PACKER=$!
for stage in "$@"; do
  IFS=: read -r name secs flags <<< "$stage"
  IFS=';' read -r -a extra <<< "$flags"
  cmd=(python3 bench/train_seeds.py --preset="${PRESET:-gpu}" --tactile=true --seeds="${SEEDS:-3}" --blind_touch_seeds="${BLIND:-0}" --time_limit_s="$secs"
       --eval_every=500000 --eval_episodes=256 --final_episodes="${FINAL:-1000}" --total_steps="${STEPS:-50000000}" --threshold=0.95
       --checkpoint_every=100000000 --out=/tmp/runs/"$name" --tag="$name" --results="$CSV" "${extra[@]}")
  echo "+ ${cmd[*]}" | tee -a "$LOG"
  "${cmd[@]}" 2>&1 | filt | tee -a "$LOG"
done
kill $PACKER 2>/dev/null; wait $PACKER 2>/dev/null; pack

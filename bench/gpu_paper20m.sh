#!/usr/bin/env bash
# Issue 18's "paper's own recipe, in full": the `paper` preset (Table I: UTD 0.25, batch 1024,
# a 1M replay, 512 envs as the issue asks) for the paper's 20M env steps, one arm per run folder,
# continued with --resume over consecutive calls on one warm machine. Why consecutive calls on
# one machine: the checkpoint holds the 1M-transition replay (about 360 MB), far over what a call
# carries or brings back (64 MiB), so the run folder (runs/, git-ignored, kept between calls on
# a warm machine) cannot outlive the machine. At about 16k env steps/s (H100) an arm needs about
# 21 min of training: three calls of this script, one straight after the other (a machine left idle
# 30 s is given back, with the run on it). Each call trains about 575 - 60 (start, compile) - 90
# (ending) s: 7M steps at 16k steps/s, so three calls are just enough, if TF32 brings the rate up. TF32 networks (network_precision=default; the algorithm
# is the paper's: TF32 changes the products' rounding, not the update rule) unless PRECISION is set.
#   carry: [".whl"];  command: TACTILE=true BUDGET=575 bash bench/gpu_paper20m.sh   (then again)
# Each call: train.py under a wall-clock limit of what the call has left, minus the time its
# ending needs (periodic evaluation, 1000 held-out episodes of the best and last policy, the
# checkpoint with its replay); the next call resumes from that checkpoint. Comes back:
# $OUT/log.txt, $OUT/train.csv, $OUT/eval.csv, $OUT/final.json, $OUT/policies.tar.gz.
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
TACTILE=${TACTILE:-true} PRECISION=${PRECISION:-default} ENDING_S=${ENDING_S:-90}
DIR=runs/paper20m_tactile_$TACTILE
ARGS=(--preset=paper --tactile="$TACTILE" --num_envs=512 --total_steps=20000000 --heldout_episodes=1000
      --network_precision="$PRECISION" --logdir="$DIR")
[[ -d $DIR/checkpoints ]] && ARGS+=(--resume)  # a time-limited stop continues (checked on the CPU)
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
echo "run folder $DIR: $(ls "$DIR" 2>/dev/null | tr '\n' ' ')" | tee -a "$LOG"
run 120 python3 train.py "${ARGS[@]}" --time_limit_s=$(( $(left) - ENDING_S ))
for f in train.csv eval.csv final.json; do [[ -f $DIR/$f ]] && cp "$DIR/$f" "$OUT/"; done
tar -czf "$OUT/policies.tar.gz" -C "$DIR" $(cd "$DIR" && ls -d policy_* seed*/policy_* 2>/dev/null) 2>/dev/null
echo "done at $(( $(date +%s) - T0 )) s; run folder: $(du -sh "$DIR" | cut -f1)" | tee -a "$LOG"

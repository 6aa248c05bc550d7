#!/usr/bin/env bash
# Issue 18, session 43's second call: networks.Dense (each layer's bias gradient summed over the
# minibatch in two stages, as LayerNorm's since session 42) against the code before (old_tree/:
# `git archive <commit before> mjx_capture bench models | tar -x -C old_tree`). The first call's
# profile (results/gpu_session43) put the column sums among the update's costliest reductions.
# Each benchmark its own process, one after another, each from its own tree:
#   1. the learner alone, the gpu presets' networks (LayerNorm critics, TF32), batch 1024 and
#      4096, A-B-B-A, the first pair profiled (kernels per update, CUDA graphs kept);
#   2. the learner with the paper preset's networks (no LayerNorm, the process's precision), b1024;
#   3. the trainer (gpu_horizon, 256 envs), old then new.
#   carry: [".whl", "old_tree"];  command: BUDGET=320 bash bench/gpu_session43b.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz (batch 1024's traces).
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
[[ -d old_tree/mjx_capture ]] || { echo "old_tree/ missing (see the header)" | tee -a "$LOG"; exit 2; }
warm_up
NEW=$PWD OLD=$PWD/old_tree
keep_traces -path '*_b1024/*'
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5
    '--agent_set=network_precision="default"')
at "$OLD" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" --profile_dir "$PROF" --tag dense_old_p1
at "$NEW" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" --profile_dir "$PROF" --tag dense_new_p1
at "$NEW"; run 35 "${IN[@]}" "${UR[@]}" --tag dense_new_p2
at "$OLD"; run 35 "${IN[@]}" "${UR[@]}" --tag dense_old_p2
PAPER=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024 --updates 256 --repeats 5)
at "$OLD"; run 25 "${IN[@]}" "${PAPER[@]}" --tag paper_dense_old
at "$NEW"; run 25 "${IN[@]}" "${PAPER[@]}" --tag paper_dense_new
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
at "$OLD"; run 60 "${IN[@]}" "${TT[@]}" --tag dense_old_sb3
at "$NEW"; run 60 "${IN[@]}" "${TT[@]}" --tag dense_new_sb3
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

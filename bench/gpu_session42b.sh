#!/usr/bin/env bash
# Issue 18, session 42's second call: the LayerNorm critics' scale and bias gradients summed in two
# stages (agents/sac/networks.py sum_rows) against the code before (old_tree/: `git archive
# <commit before> mjx_capture bench models | tar -x -C old_tree`). The first call's profile put
# 16-19 us (sb3 order) and 108 us (brax order) of a 262 / 349 us update in two reductions of 4-8
# thread blocks that exist only with LayerNorm critics. Each benchmark its own process, run from
# its own tree, one after another; batch 1024 (and 4096), LayerNorm critics, TF32 networks:
#   1. the learner (bench/update_rate.py, 256 updates x 5, profiled): old / new / new with
#      128-row blocks (a copy made here) in sb3 order, then old / new in brax order;
#   2. the trainer (bench/train_throughput.py, gpu_horizon, 256 envs): old sb3, new sb3, new brax.
#   carry: [".whl", "old_tree"];  command: BUDGET=480 bash bench/gpu_session42b.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz.
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
[[ -d old_tree/mjx_capture ]] || { echo "old_tree/ missing (see the header)" | tee -a "$LOG"; exit 2; }
warm_up
NEW=$PWD OLD=$PWD/old_tree B128=/tmp/tree128
mkdir -p $B128 && cp -r mjx_capture bench models $B128/
sed -i 's/^SUM_ROWS_BLOCK = 32$/SUM_ROWS_BLOCK = 128/' $B128/mjx_capture/agents/sac/networks.py
grep -q '^SUM_ROWS_BLOCK = 128$' $B128/mjx_capture/agents/sac/networks.py || { echo "no 128-row copy" | tee -a "$LOG"; exit 2; }
keep_traces
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5
    --profile_dir "$PROF" '--agent_set=network_precision="default"')
BRAX='--agent_set=update_order="brax"'
at "$OLD" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" --tag ln_old_sb3
at "$NEW" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" --tag ln_new_sb3
at "$B128" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" --tag ln_new128_sb3
at "$OLD" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" "$BRAX" --tag ln_old_brax
at "$NEW" "$PROF_XLA"; run 40 "${IN[@]}" "${UR[@]}" "$BRAX" --tag ln_new_brax
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
at "$OLD"; run 60 "${IN[@]}" "${TT[@]}" --tag ln_old_sb3
at "$NEW"; run 60 "${IN[@]}" "${TT[@]}" --tag ln_new_sb3
at "$NEW"; run 60 "${IN[@]}" "${TT[@]}" "$BRAX" --tag ln_new_brax
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

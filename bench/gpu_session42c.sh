#!/usr/bin/env bash
# Issue 18, session 42's third call: which block of rows sum_rows (agents/sac/networks.py) should
# take (32, the checkout's, against 128, a copy made here), learner alone A-B-B-A; then the
# trainer's brax / sb3 pair again with the two-stage sums (the second call ran sb3 then brax).
# Each benchmark its own process, one after another; LayerNorm critics, TF32 networks.
#   carry: [".whl"];  command: BUDGET=320 bash bench/gpu_session42c.sh
# Comes back: $OUT/log.txt, $OUT/results.csv.
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
B32=$PWD B128=/tmp/tree128
mkdir -p $B128 && cp -r mjx_capture bench models $B128/
sed -i 's/^SUM_ROWS_BLOCK = 32$/SUM_ROWS_BLOCK = 128/' $B128/mjx_capture/agents/sac/networks.py
grep -q '^SUM_ROWS_BLOCK = 128$' $B128/mjx_capture/agents/sac/networks.py || { echo "no 128-row copy" | tee -a "$LOG"; exit 2; }
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5
    '--agent_set=network_precision="default"')
BRAX='--agent_set=update_order="brax"'
at "$B32"; run 35 "${IN[@]}" "${UR[@]}" --tag ln_b32_p1
at "$B128"; run 35 "${IN[@]}" "${UR[@]}" --tag ln_b128_p1
at "$B128"; run 35 "${IN[@]}" "${UR[@]}" --tag ln_b128_p2
at "$B32"; run 35 "${IN[@]}" "${UR[@]}" --tag ln_b32_p2
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
at "$B32"; run 60 "${IN[@]}" "${TT[@]}" "$BRAX" --tag ln_new_brax_p2
at "$B32"; run 60 "${IN[@]}" "${TT[@]}" --tag ln_new_sb3_p2
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

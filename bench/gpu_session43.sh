#!/usr/bin/env bash
# Issue 18, session 43: SACConfig.fused_passes (one actor pass over next_obs and obs; the critic
# passes as one batched pass of stacked members) against the separate passes, in both update
# orders, on the gpu presets' networks (LayerNorm critics, TF32 products). Each benchmark its
# own process, one after another:
#   1. the learner alone (bench/update_rate.py, batch 1024 and 4096, 256 updates a call, median
#      of 5), each with a profile of one more call (kernels per update; CUDA graphs kept while
#      profiling); the trace.json.gz files come back as traces.tar.gz;
#   2. the trainer (bench/train_throughput.py, gpu_horizon, 256 envs), the same four.
#   carry: [".whl"];  command: BUDGET=430 bash bench/gpu_session43.sh
# It ran at d31e027, the one commit with fused_passes (taken out in the next): check that commit
# out to run it again; later checkouts refuse --agent_set=fused_passes.
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz.
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
TF32='--agent_set=network_precision="default"'
keep_traces
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5
    --profile_dir "$PROF" "$TF32")
for v in sb3:false sb3:true brax:true brax:false; do
  IFS=: read -r order fused <<< "$v"
  run 35 "${PROF_ENV[@]}" "${UR[@]}" "--agent_set=update_order=\"$order\"" "--agent_set=fused_passes=$fused" \
    --tag "ln_${order}_fused_${fused}"
done
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
for v in sb3:false sb3:true brax:true brax:false; do
  IFS=: read -r order fused <<< "$v"
  run 60 "${TT[@]}" "--agent_set=update_order=\"$order\"" "--agent_set=fused_passes=$fused" --tag "${order}_fused_${fused}"
done
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

#!/usr/bin/env bash
# Issue 18, session 44: bfloat16 products in the networks (SACConfig.network_precision="bf16",
# jax's dot algorithm BF16_BF16_F32: bfloat16 operands, float32 sums; parameters, Adam and the
# activations stay float32) against the gpu presets' TF32 ("default"). XLA's CPU backend ignores
# the algorithm, so only a GPU can time it. Each benchmark its own process, one after another:
#   1. the learner alone (LayerNorm critics), batch 1024 and 4096, A-B-B-A (TF32, bf16, bf16,
#      TF32), the first pair profiled (kernel time per update; CUDA graphs kept while profiling);
#   2. the trainer (gpu_horizon, 256 envs; its networks are TF32), TF32 / bf16.
# The needs are session 43's timings (a learner run 45-50 s, a trainer run about 65 s).
#   carry: [".whl"];  command: BUDGET=400 bash bench/gpu_session44b.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz (batch 1024's traces).
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
keep_traces -path '*_b1024/*'
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5)
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" '--agent_set=network_precision="default"' --tag bf16_tf32_p1
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" '--agent_set=network_precision="bf16"' --tag bf16_bf16_p1
run 50 "${UR[@]}" '--agent_set=network_precision="bf16"' --tag bf16_bf16_p2
run 50 "${UR[@]}" '--agent_set=network_precision="default"' --tag bf16_tf32_p2
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
run 70 "${TT[@]}" --tag bf16_tf32
run 70 "${TT[@]}" '--agent_set=network_precision="bf16"' --tag bf16_bf16
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

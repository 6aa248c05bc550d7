#!/usr/bin/env bash
# Issue 18, session 44, two levers against the gpu presets' learner (per-leaf Adam, TF32 networks):
#  - flat_optimizer's loop form (built in session 43: each network's parameters one vector through
#    a loop of updates, so Adam, its step and the Polyak average are one pass per network;
#    Agent.loop_form). On the CPU it cut the update loop's work items per update from 355 to 302;
#  - bfloat16 products (network_precision="bf16", jax's dot algorithm BF16_BF16_F32: bfloat16
#    operands, float32 sums, everything else float32). XLA's CPU backend ignores the algorithm,
#    so only a GPU can time it.
# Each benchmark its own process, one after another, LayerNorm critics:
#   1. the learner alone, batch 1024 and 4096, in the symmetric order leaf, flat, bf16, bf16,
#      flat, leaf; the first of each profiled (kernels per update; CUDA graphs kept while profiling);
#   2. the trainer (gpu_horizon, 256 envs: TF32 networks, per-leaf Adam): leaf, flat, bf16.
# The needs are session 43's timings (a learner run 45-50 s, a trainer run about 65 s). The
# paper preset's learner pair planned in session 43 did not fit beside bf16 (a call is 600 s).
#   carry: [".whl"];  command: BUDGET=575 bash bench/gpu_session44.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz (batch 1024's traces).
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
keep_traces -path '*_b1024/*'
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5)
LEAF=('--agent_set=network_precision="default"' --agent_set=flat_optimizer=false)
FLAT=('--agent_set=network_precision="default"' --agent_set=flat_optimizer=true)
BF16=('--agent_set=network_precision="bf16"' --agent_set=flat_optimizer=false)
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" "${LEAF[@]}" --tag flatloop_leaf_p1
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" "${FLAT[@]}" --tag flatloop_flat_p1
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" "${BF16[@]}" --tag bf16_p1
run 50 "${UR[@]}" "${BF16[@]}" --tag bf16_p2
run 50 "${UR[@]}" "${FLAT[@]}" --tag flatloop_flat_p2
run 50 "${UR[@]}" "${LEAF[@]}" --tag flatloop_leaf_p2
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
run 70 "${TT[@]}" --agent_set=flat_optimizer=false --tag flatloop_leaf
run 70 "${TT[@]}" --agent_set=flat_optimizer=true --tag flatloop_flat
run 70 "${TT[@]}" '--agent_set=network_precision="bf16"' --tag bf16
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

#!/usr/bin/env bash
# Issue 18, prepared in session 43 (no device time left to run it): flat_optimizer's loop form
# (each network's parameters one vector through a loop of updates: Adam, its step and the Polyak
# average one pass per network; Agent.loop_form) against per-leaf Adam. On the CPU it cut the
# update loop's work items per update from 355 to 302 (gpu preset, LayerNorm critics, b1024).
# Each benchmark its own process, one after another, the gpu presets' networks (LayerNorm
# critics, TF32) unless said:
#   1. the learner alone, batch 1024 and 4096, A-B-B-A (per leaf, flat, flat, per leaf), the
#      first pair profiled (kernels per update; CUDA graphs kept while profiling);
#   2. the trainer (gpu_horizon, 256 envs), per leaf / flat;
#   3. the paper preset's learner (no LayerNorm, the process's precision), b1024, per leaf / flat
#      (last: its compile autotunes at `highest`, about 50 s).
# The needs are session 43's timings (a learner run 45-50 s, a trainer run about 65 s).
#   carry: [".whl"];  command: BUDGET=540 bash bench/gpu_session44.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz (batch 1024's traces).
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
keep_traces -path '*_b1024/*'
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024,4096 --layer_norm --updates 256 --repeats 5
    '--agent_set=network_precision="default"')
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" --agent_set=flat_optimizer=false --tag flatloop_leaf_p1
run 55 "${PROF_ENV[@]}" "${UR[@]}" --profile_dir "$PROF" --agent_set=flat_optimizer=true --tag flatloop_flat_p1
run 50 "${UR[@]}" --agent_set=flat_optimizer=true --tag flatloop_flat_p2
run 50 "${UR[@]}" --agent_set=flat_optimizer=false --tag flatloop_leaf_p2
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
run 70 "${TT[@]}" --agent_set=flat_optimizer=false --tag flatloop_leaf
run 70 "${TT[@]}" --agent_set=flat_optimizer=true --tag flatloop_flat
PAPER=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024 --updates 256 --repeats 5)
run 70 "${PAPER[@]}" --agent_set=flat_optimizer=false --tag paper_flatloop_leaf
run 70 "${PAPER[@]}" --agent_set=flat_optimizer=true --tag paper_flatloop_flat
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

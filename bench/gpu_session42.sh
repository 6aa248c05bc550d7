#!/usr/bin/env bash
# Issue 18, after session 41: why is brax's update order 28-40% slower in bench/update_rate.py on
# an H100 (256 updates a call) when the trainer (16 updates an iteration) runs it 2% faster?
# Each benchmark its own process, one after another, the gpu presets' networks (LayerNorm critics,
# TF32 products), batch 1024:
#   1. sb3 / brax at the trainer's loop length (--updates 16, 50 repeats): suspect 1, the loop;
#   2. sb3 / brax at 256 updates, each with a jax.profiler trace of one more call
#      (--profile_dir; bench/profile_summary.py prints the kernels per update and adds the rows
#      device_us_per_update_b1024 and device_busy_share_b1024), with CUDA graphs kept while
#      profiling (--xla_enable_command_buffers_during_profiling, else the traced call is not the
#      timed one); the traces' trace.json.gz files (not the larger xplane.pb) come back as traces.tar.gz;
#   3. sb3 without LayerNorm critics, beside 2's sb3 (LayerNorm's cost in the learner);
#   4. the trainer's pair again (session 41 ran it once: brax +2%), brax first this time.
#   carry: [".whl"];  command: BUDGET=420 bash bench/gpu_session42.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/traces.tar.gz.
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
TF32='--agent_set=network_precision="default"'
BRAX='--agent_set=update_order="brax"'
UR=(python3 bench/update_rate.py --out "$CSV" --batch_sizes 1024 "$TF32")
keep_traces
run 25 "${UR[@]}" --layer_norm --updates 16 --repeats 50 --tag tf32_sb3_u16
run 25 "${UR[@]}" --layer_norm --updates 16 --repeats 50 "$BRAX" --tag tf32_brax_u16
run 30 "${PROF_ENV[@]}" "${UR[@]}" --layer_norm --updates 256 --repeats 5 --profile_dir "$PROF" --tag tf32_sb3_prof
run 30 "${PROF_ENV[@]}" "${UR[@]}" --layer_norm --updates 256 --repeats 5 --profile_dir "$PROF" "$BRAX" --tag tf32_brax_prof
run 25 "${PROF_ENV[@]}" "${UR[@]}" --updates 256 --repeats 5 --profile_dir "$PROF" --tag tf32_sb3_noln
TT=(python3 bench/train_throughput.py --out "$CSV" --preset gpu_horizon --num_envs 256 --iters 50 --chunks 3
    --bare_env=false)
run 60 "${TT[@]}" "$BRAX" --tag brax_p2
run 60 "${TT[@]}" --tag sb3_p2
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

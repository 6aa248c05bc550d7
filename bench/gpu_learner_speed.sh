#!/usr/bin/env bash
# Issue 18 on one device call: the learner alone (old vs new update loop, batch 1024-8192, unroll,
# command buffers, TF32), the trainer (old vs new, gpu and paper presets), start-up (compile
# cache off / cold / warm). Every benchmark is its own process, one after another, so no compile
# overlaps a timed part. Needs old_tree/ (`git archive 1c3b5c1 mjx_capture bench models | tar -x
# -C old_tree`: the code before this issue's changes) and the wheels:
#   carry: [".whl", "old_tree"];  command: bash bench/gpu_learner_speed.sh
# Comes back: $OUT/results.csv, $OUT/log.txt.
set -uo pipefail
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.max.sm,driver_version --format=csv | tee -a "$LOG"
UR="python3 bench/update_rate.py --out $CSV --updates 256 --repeats 5"
run 40 $UR --code_root=old_tree --tag old_code
run 40 $UR --tag new_code
run 25 $UR --batch_sizes 1024,4096 --unroll 4 --tag new_unroll4
run 25 env JAX_DEFAULT_MATMUL_PRECISION=default $UR --batch_sizes 1024,4096 --tag new_tf32
run 25 env XLA_FLAGS="$BASE_XLA --xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE" \
  $UR --batch_sizes 1024,4096 --tag new_cmdbuf_while
TT="bench/train_throughput.py --out $CSV --bare_env=false --chunks 3"
run 60 python3 old_tree/$TT --num_envs 256 --preset gpu --iters 50 --tag old_code
run 60 python3 $TT --num_envs 256 --preset gpu --iters 50 --tag new_code
run 60 python3 old_tree/$TT --num_envs 512 --preset paper --iters 20 --tag old_code
run 60 python3 $TT --num_envs 512 --preset paper --iters 20 --tag new_code
run 150 python3 bench/compile_time.py --preset gpu --out $CSV
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

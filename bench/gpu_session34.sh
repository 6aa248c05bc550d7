#!/usr/bin/env bash
# Session 34's last call (issue 18, "less compile"): what XLA's own compile options buy a cold
# start of `train.py --preset=gpu` (launch to the first train.csv row, an empty cache folder and
# program store, as a user's first run meets them: bench/compile_time.py), each start its own
# process, one after another: the shipped flags, then GEMM autotuning off
# (--xla_gpu_autotune_level=0), then that and LLVM at optimisation level 0 as well.
#   carry: [".whl"] (with flatbuffers)
#   command: BUDGET=330 bash bench/gpu_session34.sh
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/gpu_lib.sh
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
for v in "shipped:" "autotune0:--xla_gpu_autotune_level=0" \
         "autotune0_llvm_o0:--xla_gpu_autotune_level=0 --xla_backend_optimization_level=0"; do
  name=${v%%:*}
  XLA_FLAGS="$BASE_XLA ${v#*:}" run 100 python3 bench/compile_time.py --preset gpu --caches cold \
    --tag "xla_$name" --out "$CSV"
done

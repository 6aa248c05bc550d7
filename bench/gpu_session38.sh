#!/usr/bin/env bash
# Session 38, issue 18 ("compiles that are paid once"): how much of a cold start of
# `train.py --preset=gpu` is XLA's GEMM autotuning, and whether autotuning results saved by one
# start (--xla_gpu_dump_autotune_results_to) and loaded by the next
# (--xla_gpu_load_autotune_results_from; what is not in the file is autotuned as usual) take it
# off a start whose compilation cache and program store are empty. A file per card model could
# then ship with the package. One warm-up process first, then cold starts (bench/compile_time.py:
# launch to the first train.csv row, an empty cache folder and program store each time), each its
# own process: one that writes the file, then load plain plain load.
#   carry: [".whl"] (with flatbuffers);  command: BUDGET=330 bash bench/gpu_session38.sh
# Comes back: $OUT/log.txt, $OUT/results.csv (rows compile_gpu/autotune_*), $OUT/autotune.textproto.
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/gpu_lib.sh
warm_up
AT=$OUT/autotune.textproto
start() {  # start TAG EXTRA_XLA_FLAGS
  run 75 env XLA_FLAGS="$BASE_XLA $2" python3 bench/compile_time.py --preset gpu --caches cold --tag "$1" --out "$CSV"
}
start autotune_dump "--xla_gpu_dump_autotune_results_to=$AT"
ls -l "$AT" 2>&1 | tee -a "$LOG"
[[ -s $AT ]] && echo "autotune results: $(grep -c 'results {' "$AT") entries" | tee -a "$LOG"
for mode in load plain plain load; do
  if [[ $mode == load ]]; then start autotune_load "--xla_gpu_load_autotune_results_from=$AT"; else start autotune_plain ""; fi
done
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

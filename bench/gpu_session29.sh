#!/usr/bin/env bash
# The device call session 29 prepared for issue 18, each benchmark its own process, one after
# another: the multi-seed chunk in its three forms (`shared` ships; `vmapped` is the form before
# the fix, `lockstep` the first fix) for `gpu_demo` at 3 seeds; then the start-up of `gpu_demo`
# at 3 seeds, cold and warm cache, to its first chunk (where a warm start's ~30 s go); then time
# to success from launch on the fixed trainer, 115 s cold and 60 s warm, 1000 held-out episodes.
#   carry: [".whl"];  command: BUDGET=560 bash bench/gpu_session29.sh
# Comes back: $OUT/results.csv, $OUT/log.txt, $OUT/tts/ (each start's final.json, eval.csv, train.csv).
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
for form in shared vmapped lockstep; do
  run 75 python3 bench/chunk_forms.py --preset gpu_demo --seeds 3 --chunks 5 --form "$form" --out "$CSV"
done
run 150 python3 bench/compile_time.py --preset gpu_demo --caches cold,warm --extra=--seeds=3 --out "$CSV"
run 260 python3 bench/time_to_success.py --preset gpu_demo --seeds 3 --budgets cold:115,warm:60 \
  --heldout_episodes 1000 --keep "$OUT/tts" --out "$CSV"
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

#!/usr/bin/env bash
# The device call of session 30 for issue 18, each benchmark its own process, one after another:
# start-up of `train.py --preset=gpu` (launch to its first chunk) with the program store
# (mjx_capture/program_store.py) and without it (--store_programs=false), a cold and a warm
# start each; time to success from launch on `gpu_demo` at 3 seeds, 115 s cold and 60 s warm,
# 1000 held-out episodes (the store on); the multi-seed chunk forms (`shared` ships, `vmapped` is
# the form before session 29's fix) if time is left.
#   carry: [".whl"] (with flatbuffers, see gpu_lib.sh);  command: BUDGET=570 bash bench/gpu_session30.sh
# Comes back: $OUT/results.csv, $OUT/log.txt, $OUT/tts/ (each start's final.json, eval.csv, train.csv).
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
python3 -c "import flatbuffers" 2>&1 | tee -a "$LOG"
run 80 python3 bench/compile_time.py --preset gpu --caches cold,warm --tag programs_on --out "$CSV"
run 80 python3 bench/compile_time.py --preset gpu --caches cold,warm --tag programs_off \
  --extra=--store_programs=false --out "$CSV"
run 250 python3 bench/time_to_success.py --preset gpu_demo --seeds 3 --budgets cold:115,warm:60 \
  --heldout_episodes 1000 --keep "$OUT/tts" --out "$CSV"
for form in shared vmapped; do
  run 70 python3 bench/chunk_forms.py --preset gpu_demo --seeds 3 --chunks 5 --form "$form" --out "$CSV"
done
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

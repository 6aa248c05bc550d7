#!/usr/bin/env bash
# Session 37, issue 18 ("less compile"): a cold start of `train.py --preset=gpu` with the start
# state compiled in the background while the chunk is traced, and the stored chunk compiled in
# the background while the evaluations are traced (Trainer.init_ahead, Trainer.prepare), against
# the code before it. `old_tree/` is that code, made on the host before the call:
#   mkdir old_tree && git archive 64345dc mjx_capture train.py bench models | tar -x -C old_tree
#   cp bench/compile_time.py old_tree/bench/     # the same benchmark for both (it prints train.py's start-up)
# One warm-up process first, then cold and warm starts (bench/compile_time.py: launch to the first
# train.csv row; cold = an empty cache folder and program store, warm = the folder the cold start
# filled), in the order old new new old, each start its own process, one after another.
#   carry: [".whl", "old_tree"] (.whl with flatbuffers; old_tree/ is git-ignored, so only carry brings it)
#   command: BUDGET=480 bash bench/gpu_session37.sh   (CACHES=cold: cold starts only, about 100 s each)
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/gpu_lib.sh
[[ -f old_tree/train.py ]] || { echo "old_tree/ is missing (see this script's header)" | tee -a "$LOG"; exit 2; }
warm_up
declare -A TREE=([old]=old_tree [new]=.)
for name in old new new old; do
  run 120 python3 "${TREE[$name]}/bench/compile_time.py" --preset gpu --caches "${CACHES:-cold,warm}" --tag "start_$name" --out "$CSV"
done
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

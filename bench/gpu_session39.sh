#!/usr/bin/env bash
# Session 39, issue 18 ("compiles that are paid once"): the shipped XLA autotuning results
# (mjx_capture/autotune.py) on the card. One warm-up process, then cold starts of
# `train.py --preset=gpu` (bench/compile_time.py: launch to the first train.csv row, an empty
# cache folder and program store each time), each its own process: the first writes XLA's
# autotuning results (--xla_gpu_dump_autotune_results_to); that file is then put where the
# package ships it (mjx_capture/autotune_results/jaxlib-<version>.textproto), so that the next start
# finds it as a user's would, through compile_cache.enable; then without it, and so on
# (shipped plain shipped plain, as the budget allows).
#   carry: [".whl"] (with flatbuffers);  command: BUDGET=225 bash bench/gpu_session39.sh (session 39's call)
# Comes back: $OUT/log.txt, $OUT/results.csv (rows compile_gpu/autotune_*), $OUT/autotune.textproto.
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/gpu_lib.sh
warm_up
python3 -c "from mjx_capture import autotune; print('CUDA plugin installed:', autotune.cuda_plugin_installed())" 2>&1 | filt | tee -a "$LOG"
AT=$OUT/autotune.textproto
ship_aside "$OUT/shipped_before.textproto"  # the plain starts must not find the committed file
cold_start autotune_dump "--xla_gpu_dump_autotune_results_to=$AT"
ls -l "$AT" 2>&1 | tee -a "$LOG"
[[ -s $AT ]] || { echo "no autotuning results written" | tee -a "$LOG"; exit 4; }
echo "autotune results: $(grep -c "^entries {" "$AT") entries" | tee -a "$LOG"
mkdir -p "$(dirname "$SHIP")"
for mode in shipped plain shipped plain; do
  if [[ $mode == shipped ]]; then cp "$AT" "$SHIP"; else rm -f "$SHIP"; fi
  cold_start "autotune_$mode" ""
done
rm -f "$SHIP"  # the trap puts the committed file back
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

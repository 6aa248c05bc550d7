#!/usr/bin/env bash
# Session 40, issue 18: the shipped XLA autotuning results on an H100 (session 39 measured them on
# the H200 that wrote them). One warm-up process, then cold starts of `train.py --preset=gpu`
# (bench/compile_time.py: launch to the first train.csv row, an empty cache folder and program
# store each time), each its own process:
#   dump    autotunes and writes this card's results (--xla_gpu_dump_autotune_results_to);
#   shipped the committed file where the package ships it (in session 40's call the H200's
#           entries only, rows `autotune_h200`: a card without entries of its own in it should
#           start as a plain one does);
#   merged  the committed file merged with this card's dump (python -m mjx_capture.autotune),
#           what would ship next, found through compile_cache.enable as a user's start finds it;
#   plain   no file.
# in the order dump shipped merged plain merged plain, as the budget allows. The first starts of a
# fresh machine ran 20 s slower whatever they loaded (session 40): compare within a phase.
#   carry: [".whl"] (with flatbuffers);  command: BUDGET=560 bash bench/gpu_session40.sh (session 40's call)
# Comes back: $OUT/log.txt, $OUT/results.csv (rows compile_gpu/autotune_*), $OUT/autotune.textproto
# (this card's dump) and $OUT/merged.textproto.
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/gpu_lib.sh
warm_up
AT=$OUT/autotune.textproto
BEFORE=$OUT/shipped_before.textproto
ship_aside "$BEFORE"  # the dump and plain starts must not find the committed file
[[ -f $BEFORE ]] || { echo "no committed file $SHIP" | tee -a "$LOG"; exit 4; }
cold_start autotune_dump "--xla_gpu_dump_autotune_results_to=$AT"
[[ -s $AT ]] || { echo "no autotuning results written" | tee -a "$LOG"; exit 4; }
python3 -m mjx_capture.autotune "$BEFORE" "$AT" --out="$OUT/merged.textproto" || exit 4
python3 -c "
from mjx_capture import autotune
for name in ('$BEFORE', '$AT', '$OUT/merged.textproto'):
  print(name.rsplit('/', 1)[-1], 'entries per card:', autotune.devices(open(name).read()))" 2>&1 | tee -a "$LOG"
for mode in shipped merged plain merged plain; do
  case $mode in
    shipped) cp "$BEFORE" "$SHIP" ;;
    merged) cp "$OUT/merged.textproto" "$SHIP" ;;
    plain) rm -f "$SHIP" ;;
  esac
  cold_start "autotune_$mode" ""
done
rm -f "$SHIP"  # the trap puts the committed file back
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

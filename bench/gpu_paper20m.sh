#!/usr/bin/env bash
# Issue 18's "paper's own recipe, in full": the `paper` preset (Table I: UTD 0.25, batch 1024,
# a 1M replay, 512 envs as the issue asks) for the paper's 20M env steps, one arm per run folder,
# continued with --resume over consecutive calls on one warm machine. Why one machine: the
# checkpoint holds the 1M-transition replay (about 360 MB), far over what a call carries or brings
# back (64 MiB), so the run folder (runs/, git-ignored, kept between calls on a warm machine)
# cannot outlive the machine: a machine left idle 30 s is given back with the run on it, so the
# calls must follow one another at once. TF32 networks (network_precision=default: the update
# rule is the paper's, only the products round differently) unless PRECISION is set
# (PRECISION= for the process's `highest`).
# The budget: a session's 1,800 s of device time, the machine's start included, held at most 30
# min. Three calls of BUDGET = (status's budget_left_s - 60) / 3 each (about 570 s once the machine
# is up) train about 3 x (570 - 60 start and compile - 90 ending; 120 with PORTABLE) = 1,260 s: 19.3M steps at the
# paper preset's last measured 15.3k env steps/s (H100, highest), 20M only if TF32 is faster than
# that. A run that falls short keeps its last checkpoint's figures (train.csv, eval.csv, the
# held-out evaluation of each call's ending), but cannot be continued in another session.
#   carry: [".whl"];  command: TACTILE=true BUDGET=570 bash bench/gpu_paper20m.sh   (then again)
# Session 45 ran it so on one H100: BUDGET=570, 585, 230 trained the tactile arm to 20.07M steps
# (22.4k env steps/s with TF32 networks), then TACTILE=false BUDGET=555 one call to 8.81M.
# Session 46: TACTILE=true EXTRA="--obs_norm=true" TAG=obsnorm, BUDGET=490, 490, 560 to 20.07M steps.
# train.py's --time_limit_s is the run's whole wall-clock (a resume counts the time its checkpoint
# recorded, checkpoints/best.json's wall_s), so each call gives the time before plus what this
# call has left, less ENDING_S for the ending (periodic evaluation, 1000 held-out episodes of the
# best and last policy, the checkpoint with its replay). Comes back: $OUT/log.txt, config.json, train.csv,
# eval.csv, final.json, policies.tar.gz; with PORTABLE=1 (below) log.txt and run.tar.gz[.part-*].
set -uo pipefail
cd "$(dirname "$0")/.."
# EXTRA: more train.py flags, split at whitespace (no quoted spaces), e.g. EXTRA="--obs_norm=true"
# (the check session 45 left: whether the tactile arm's critic explodes without it), with TAG
# naming the run folder apart (runs/paper20m_tactile_true_TAG); EXTRA without TAG is refused
# (before the wheels are installed), so that other flags never continue the plain run's folder.
# SEEDS=N trains N seeds in one program (train.py --seeds). PORTABLE=1: a run that outlives its
# machine and its session. It keeps full checkpoints where it trains, so that the calls on one warm
# machine resume exactly, and each call packs the run folder with a stripped copy of its newest
# checkpoint into $OUT/run.tar.gz (bench/pack_run.sh with STRIP=1: without the replay and the envs'
# state, about 3.3 MiB per seed where the replay alone is 360 MB; split into run.tar.gz.part-* of
# 15 MiB where larger, as a call brings back files of 16 MiB at most). To go on in a later session,
# on a fresh machine:
#   mkdir -p runs && cat <files_at>/run.tar.gz* | tar -xzf - -C runs
#   carry: [".whl", "runs/<DIR's name>"];  command: the same, with the same TACTILE, SEEDS, PORTABLE
# (the carried tree holds 64 MiB: the wheels take 39 MB and the tracked files without results/
# about 8.5 MB, so delete results/ from the checkout for the call, and carry at most about 19 MB
# of run: 5 seeds). The first resume of a session refills the replay with the restored policy (not
# an exact resume; train.py says so, and bench/refill_cost.py measures what it costs); the next
# calls on that machine resume exactly from the full checkpoints written since. The strip's own
# process (imports, the start state from JAX's cache, the restore) is why ENDING_S is larger:
# session 48's first such call (3 seeds, H200) ended about 30 s after its time limit, pack included.
TACTILE=${TACTILE:-true} PRECISION=${PRECISION-default} EXTRA=${EXTRA:-} TAG=${TAG:-}
SEEDS=${SEEDS:-1} PORTABLE=${PORTABLE:-0}
[[ -n $EXTRA && -z $TAG ]] && { echo "EXTRA=\"$EXTRA\" needs a TAG (the run folder's name)" >&2; exit 2; }
[[ $SEEDS =~ ^[1-9][0-9]*$ ]] || { echo "SEEDS=$SEEDS: a whole number of seeds, 1 or more" >&2; exit 2; }
[[ $PORTABLE == 0 || $PORTABLE == 1 ]] || { echo "PORTABLE=$PORTABLE: 0 or 1" >&2; exit 2; }
ENDING_S=${ENDING_S:-$(( PORTABLE ? 120 : 90 ))}
DIR=runs/paper20m_tactile_$TACTILE${TAG:+_$TAG}
(( SEEDS > 1 )) && DIR+=_seeds$SEEDS
(( PORTABLE )) && DIR+=_portable
read -r -a EXTRA_ARGS <<< "$EXTRA"
(( SEEDS > 1 )) && EXTRA_ARGS+=(--seeds="$SEEDS")
ARGS=(--preset=paper --tactile="$TACTILE" --num_envs=512 --total_steps=20000000 --heldout_episodes=1000
      --network_precision="$PRECISION" --logdir="$DIR" "${EXTRA_ARGS[@]}")
# DRY_RUN=1: say the run folder and the command (before --resume and the time limit), nothing more.
[[ ${DRY_RUN:-0} == 1 ]] && { echo "$DIR"; echo "train.py ${ARGS[*]}"; exit 0; }
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
# A completed checkpoint is a folder named by its step alone (orbax writes to STEP.orbax-checkpoint-
# tmp-* first): a call killed in its first save leaves none, and the next starts afresh rather
# than fail to resume.
PREV=0
if ls "$DIR/checkpoints" 2>/dev/null | grep -qx '[0-9][0-9]*'; then
  ARGS+=(--resume)
  PREV=$(python3 -c "import json; print(int(json.load(open('$DIR/checkpoints/best.json'))['wall_s']))")
elif [[ -d $DIR ]]; then
  echo "run folder $DIR holds no completed checkpoint: starting afresh" | tee -a "$LOG"; rm -rf "$DIR"
fi
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$LOG"
echo "run folder $DIR: $(ls "$DIR" 2>/dev/null | tr '\n' ' ')" | tee -a "$LOG"
echo "wall-clock before this call: $PREV s" | tee -a "$LOG"
run 120 python3 train.py "${ARGS[@]}" --time_limit_s=$(( PREV + $(left) - ENDING_S ))
# A call brings back 8 files at most: a portable run's folder comes whole in run.tar.gz (its logs,
# final.json and policies with it), so that its parts have the room.
# A pack that fails (no checkpoint yet, too large, a failed strip, or one that runs past what the
# call has left, at least 30 s) brings back the plain files instead.
PACK_LIMIT=$(( $(left) > 30 ? $(left) : 30 ))
if ! (( PORTABLE )) || ! STRIP=1 timeout "$PACK_LIMIT" bash bench/pack_run.sh "$DIR" "$OUT" 2>&1 | { filt || true; } \
     | tee -a "$LOG"; then
  for f in config.json train.csv eval.csv final.json; do [[ -f $DIR/$f ]] && cp "$DIR/$f" "$OUT/"; done
  tar -czf "$OUT/policies.tar.gz" -C "$DIR" $(cd "$DIR" && ls -d policy_* seed*/policy_* 2>/dev/null) 2>/dev/null
fi
echo "done at $(( $(date +%s) - T0 )) s; run folder: $(du -sh "$DIR" | cut -f1)" | tee -a "$LOG"

#!/usr/bin/env bash
# One device call: install the carried wheels, then run the given stages, logging under $OUT.
#   bash bench/gpu_call.sh bench "seeds:NAME:SECONDS:--flag=value,--flag=value" ...   (stages below)
# The peer side by side (issue 4), ours then brax at the same settings, then the comparison:
#   bash bench/gpu_call.sh "run:ours_peer:280:--preset=gpu,--tactile=true,--total_steps=2000000,..." \
#     "brax:brax_gpu:2000000:--num_envs=256,--obs_norm=true,--critic_layer_norm=true,..." \
#     compare:brax_gpu:ours_peer            (the commands that ran: bench/RESULTS.md, "The peer on the GPU")
# Comes back: $OUT/results.csv (bench rows), $OUT/log.txt, $OUT/runs.tar.gz (small run files,
# re-packed every 20 s so that a command stopped at its limit still returns what it had).
set -uo pipefail
source "$(dirname "$0")/gpu_lib.sh"   # wheels, environment, $OUT, $LOG, filt
mkdir -p /tmp/runs /tmp/parts
# A training stage whose SECONDS is "rest" gets what is left of CALL_BUDGET_S (counted from here),
# less a margin for its final evaluation and export;
CALL_T0=$(date +%s); CALL_BUDGET_S=${CALL_BUDGET_S:-570}
# "half" gets half of what is left (for the first of two runs that share the rest).
secs_or_rest() {
  local left=$(( CALL_BUDGET_S - ($(date +%s) - CALL_T0) ))
  case $1 in rest) echo $(( left - 50 )) ;; half) echo $(( (left - 100) / 2 )) ;; *) echo "$1" ;; esac
}
nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.max.sm,driver_version --format=csv | tee -a "$LOG"
python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)" 2>&1 | tee -a "$LOG"
# Stages here run to their own limits (secs_or_rest), not to gpu_lib's `run` budget check.
logged() { echo "+ $*" | tee -a "$LOG"; "$@" 2>&1 | filt | tee -a "$LOG"; }
pack() { (cd /tmp/runs && tar czf "$OUT/.runs.tmp" --exclude=checkpoints --exclude='events.*' . 2>/dev/null \
          && mv "$OUT/.runs.tmp" "$OUT/runs.tar.gz"); }
(while sleep 20; do pack; done) & PACKER=$!
# Every benchmark as its own process, all started together: their compiles overlap on the host's
# cores, and the timed parts take turns on the GPU through the BENCH_GATE file lock. The other
# processes' compiles (XLA autotunes on the GPU) still overlap a timed part, so these figures are
# lower bounds with a wide spread (bench/RESULTS.md, session 3); the env/variants/train stages,
# one process after another, give clean ones.
bench_all() {
  export BENCH_GATE=/tmp/bench.gate XLA_PYTHON_CLIENT_PREALLOCATE=false
  local jobs=(
    "env512|bench/env_throughput.py --num_envs 512 --steps 200"
    "env2048|bench/env_throughput.py --num_envs 2048 --steps 200"
    "env8192|bench/env_throughput.py --num_envs 8192 --steps 200"
    "env16384|bench/env_throughput.py --num_envs 16384 --steps 200"
    "phys8192|bench/env_throughput.py --num_envs 8192 --steps 200 --only physics_only"
    "condim8192|bench/env_throughput.py --num_envs 8192 --steps 200 --only env_step_condim1"
    "phys512|bench/env_throughput.py --num_envs 512 --steps 200 --only physics_only"
    "train512|bench/train_throughput.py --num_envs 512 --preset paper --iters 20 --chunks 3"
    "train2048|bench/train_throughput.py --num_envs 2048 --preset paper --iters 5 --chunks 2"
    "fast2048|bench/train_throughput.py --num_envs 2048 --preset fast --iters 20 --chunks 3"
  )
  if [[ ${GPU_CALL_SMOKE:-} ]]; then  # a tiny version of the same jobs, to try this script on a CPU
    jobs=("env16|bench/env_throughput.py --num_envs 16 --steps 10"
          "phys16|bench/env_throughput.py --num_envs 16 --steps 10 --only physics_only"
          "train16|bench/train_throughput.py --num_envs 16 --preset cpu --iters 2 --chunks 1 --buffer_size 10000")
  fi
  if [[ ${BENCH_ONLY:-} ]]; then  # a subset by name, e.g. BENCH_ONLY="env512 train512"
    local keep=() k
    for k in "${jobs[@]}"; do [[ " $BENCH_ONLY " == *" ${k%%|*} "* ]] && keep+=("$k"); done
    jobs=("${keep[@]}")
  fi
  local pids=() j
  for j in "${jobs[@]}"; do
    timeout ${BENCH_TIMEOUT_S:-300} python3 ${j#*|} --out /tmp/parts/${j%%|*}.csv > /tmp/parts/${j%%|*}.log 2>&1 & pids+=($!)
  done
  wait "${pids[@]}"
  for j in "${jobs[@]}"; do echo "== ${j#*|}" | tee -a "$LOG"; filt < /tmp/parts/${j%%|*}.log | tee -a "$LOG"; done
  python3 - "$OUT/results.csv" /tmp/parts/*.csv <<'PY'
import csv, os, sys
out, parts = sys.argv[1], sys.argv[2:]
tables = [list(csv.reader(open(p))) for p in parts if os.path.getsize(p)]
fresh = not os.path.exists(out) or os.path.getsize(out) == 0
with open(out, "a", newline="") as f:
  w = csv.writer(f)
  if fresh and tables:
    w.writerow(tables[0][0])
  for t in tables:
    w.writerows(t[1:])
PY
  unset BENCH_GATE XLA_PYTHON_CLIENT_PREALLOCATE
}
for stage in "$@"; do
  echo "== stage $stage at $(date +%T)" | tee -a "$LOG"
  case $stage in
    bench) bench_all ;;
    env) logged python3 bench/env_throughput.py --num_envs 512,2048,8192,16384 --steps 200 --out "$OUT/results.csv" ;;
    variants) logged python3 bench/env_throughput.py --num_envs 8192 --steps 200 --variants --out "$OUT/results.csv" ;;
    train) logged python3 bench/train_throughput.py --num_envs 512,2048 --preset paper --iters 20 --out "$OUT/results.csv" ;;
    scaling) logged python3 bench/scaling.py --devices 1,2,4,8 --envs_per_device 4096 --out "$OUT/results.csv" ;;
    cmdbuf)  # the latency-bound paper update loop, with and without XLA's CUDA graphs for loops
      logged python3 bench/train_throughput.py --num_envs 512 --preset paper --iters 20 --bare_env=false \
        --out "$OUT/results.csv"
      XLA_FLAGS="$XLA_FLAGS --xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL" logged python3 \
        bench/train_throughput.py --num_envs 512 --preset paper --iters 20 --bare_env=false \
        --tag cmdbuf_while --out "$OUT/results.csv" ;;
    trainfast) logged python3 bench/train_throughput.py --num_envs 2048 --preset fast --iters 20 --out "$OUT/results.csv" ;;
    run:*)  # run:NAME:SECONDS:extra,flags,comma,separated
      IFS=: read -r _ name secs extra <<< "$stage"; secs=$(secs_or_rest "$secs")
      logged python3 train.py --logdir=/tmp/runs/$name --time_limit_s=$secs ${extra//,/ } ;;
    seeds:*)  # seeds:NAME:SECONDS:extra,flags  (bench/train_seeds.py, several seeds in one program)
      IFS=: read -r _ name secs extra <<< "$stage"; secs=$(secs_or_rest "$secs")
      mkdir -p /tmp/runs/$name
      logged python3 bench/train_seeds.py --out=/tmp/runs/$name --time_limit_s=$secs --results="$OUT/results.csv" ${extra//,/ } ;;
    brax:*)  # brax:NAME:STEPS:extra,flags  (bench/brax_peer.py, the peer trainer)
      IFS=: read -r _ name steps extra <<< "$stage"
      mkdir -p /tmp/runs/$name
      logged python3 bench/brax_peer.py --out=/tmp/runs/$name --total_steps=$steps ${extra//,/ } ;;
    compare:*)  # compare:BRAXNAME:OURSNAME  (bench/peer_compare.py over two stages of this call)
      IFS=: read -r _ bname oname <<< "$stage"
      logged python3 bench/peer_compare.py --brax=/tmp/runs/$bname --ours=/tmp/runs/$oname --out="$OUT/results.csv" ;;
    *) echo "unknown stage $stage" | tee -a "$LOG" ;;
  esac
  cp "$LOG" /tmp/runs/log.txt; pack
done
kill $PACKER 2>/dev/null
ls -la "$OUT"

#!/usr/bin/env bash
# Issue 18, session 44: does learning keep with bfloat16 products (network_precision="bf16",
# +4.8% learner updates/s and +3.3% trainer steps/s at batch 1024 in gpu_session44.sh)? XLA's CPU
# backend ignores the dot algorithm, so only a GPU can check it. gpu_horizon (TF32 networks) and
# the same with bf16, tactile, 3 seeds vmapped in one program each, the same 3M env steps per
# seed, 1000 held-out episodes per seed; one arm after the other.
#   carry: [".whl"];  command: BUDGET=565 bash bench/gpu_session44b.sh
# At 3M steps both arms were still climbing (seeds 0.02-0.96), so a second call trained seeds 10-12
# to 6M steps:  STEPS=6000000 SEED=10 TAG=6M LIMIT=245 BUDGET=545 bash bench/gpu_session44b.sh
# Comes back: $OUT/log.txt, $OUT/results.csv, $OUT/runs/*/config.json, final.json, train.csv,
# eval.csv (config.json too, so that a folder is a run folder for docs/plot_seeds.py and the
# ablation notebook; session 44's two calls ran before it was copied).
set -uo pipefail
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false
source bench/gpu_lib.sh
warm_up
STEPS=${STEPS:-3000000} SEED=${SEED:-0} TAG=${TAG:-3M} LIMIT=${LIMIT:-250}
TS=(python3 bench/train_seeds.py --preset=gpu_horizon --tactile=true --seeds=3 --seed="$SEED" --total_steps="$STEPS"
    --eval_every=1000000 --final_episodes=1000 --time_limit_s="$LIMIT" --results "$CSV")
rm -rf /tmp/runs
run $(( LIMIT + 10 )) "${TS[@]}" --out=/tmp/runs/tf32 --tag="_tf32_$TAG"
run $(( LIMIT + 10 )) "${TS[@]}" '--agent_set=network_precision="bf16"' --out=/tmp/runs/bf16 --tag="_bf16_$TAG"
for r in tf32 bf16; do
  mkdir -p "$OUT/runs/$r" && cp /tmp/runs/$r/{config.json,final.json,train.csv,eval.csv} "$OUT/runs/$r/" 2>/dev/null
done
echo "done at $(( $(date +%s) - T0 )) s" | tee -a "$LOG"

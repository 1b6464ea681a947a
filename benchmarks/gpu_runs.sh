#!/usr/bin/env bash
# The GPU runs the open issues need, each one device command of a few minutes (the device tool's
# limit is 10 minutes a command). Stage the wheels first (../shared/tools/gpu/README.md: pack.sh,
# then one call per part with its carry); every step below then runs as
#
#   test -f /tmp/site/.ready && export PYTHONPATH=/tmp/site && bash benchmarks/gpu_runs.sh STEP
#
# and writes its results under $OUT (at most 8 files come back, two folders deep).
#
# Fewest calls (the machine goes back 30 s after a call, and each start costs minutes of device time):
#   1. carry [".gpu/p1"]:                 bash .gpu/p1/stage.sh; bash benchmarks/gpu_runs.sh generator-play
#   2. carry [".gpu/p2", ".gpu/p3", ...]: bash .gpu/p2/stage.sh; bash .gpu/p3/stage.sh && export
#      PYTHONPATH=/tmp/site && bash benchmarks/gpu_runs.sh measure-physics   (p2 + p3 + the tree fit one
#      transfer); `measure` does both steps where the site is staged already.
#   3. the training steps below, one call each.
# The device gets the working tree only, not ../shared: the tracker steps read the real replays from
# .gpu/real when it exists (made by `bash benchmarks/gpu_runs.sh stage-real` here; carry ".gpu/real").
#
# Steps:
#   stage-real         (here, not on the device) copy the 6 real replays the tracker steps use into
#                      .gpu/real (10 MB, ignored by git).
#   generator-play     (torch only, so it can share the first staging call) the generator's 3-minute
#                      map with 64 candidates on CUDA: shipped model x 1/8/32 maps, Table-1 size x 1/8,
#                      and with the TorchSaber scorer when warp is importable.
#   measure-physics    population runs per GPU-hour, then physics speed vs testspeed (~6 minutes).
#   measure            generator-play, then measure-physics, each capped so the whole step ends within
#                      about 7 minutes; every benchmark number the open issues ask for besides training.
#   tracker [SECONDS]  fine-tune the shipped tracker policy on scripted plays of all skills, synthetic
#                      swings and chunks of 3 real replays, then evaluate on held-out plays and the 3
#                      other replays with hands x1 and x20 (and Fig. 3 scores). Resumes when the
#                      previous run's folder was carried as .gpu/tracker_run (copy the fetched files
#                      there; `carry: [".gpu/tracker_run"]`). Default 420 s of training.
#   tracker-eval       evaluate .gpu/tracker_run/policy.pt (or the shipped policy) only.
#   generator [SECONDS] train the Table-1 generator on the demo corpus exported beforehand on the CPU
#                      side (`python benchmarks/generator_gpu_train.py export --lake ./lake --out
#                      .gpu/gen/corpus.pkl.gz`, carry ".gpu/gen"), resuming from .gpu/gen/run when
#                      carried back there, then play the held-out maps with 64 candidates vs argmax.
#   speed              physics steps/s of our humanoid vs mujoco_warp testspeed (1024-32768 worlds),
#                      and the generator's 3-minute-map play time with 64 candidates on CUDA.
#   population         playtest runs per GPU-hour (kinematic, physics, heavy hands; physics batched
#                      over MuJoCo Warp worlds) and the projected cost of the paper's 400 x 60 study.
set -euo pipefail
cd "$(dirname "$0")/.."
: "${OUT:?set OUT (the device tool does)}"
export GIT_COMMIT="${GIT_COMMIT:-$(git rev-parse --short HEAD 2>/dev/null || echo unknown)}"
if [ -z "${REAL_DATA:-}" ] && [ -d .gpu/real ] && [ "${1:-}" != stage-real ]; then REAL_DATA=.gpu/real; fi
R="${REAL_DATA:-../shared/data/real}"
TRAIN_REAL="$R/metaguard-simsaber/bang/replay.bsor,$R/metaguard-simsaber/naughty-little-demon/replay.bsor,$R/metaguard-xror/sample2.bsor"
EVAL_REAL="$R/metaguard-simsaber/as-it-was/replay.bsor,$R/metaguard-simsaber/king-for-a-day/replay.bsor,$R/metaguard-xror/sample1.bsor"
step="${1:?usage: gpu_runs.sh stage-real | generator-play | measure-physics | measure | tracker [SECONDS] | tracker-eval | generator [SECONDS] | speed | population}"

case "$step" in
  stage-real)
    # exactly the files TRAIN_REAL and EVAL_REAL name, at the same paths under .gpu/real
    for f in ${TRAIN_REAL//,/ } ${EVAL_REAL//,/ }; do
      rel="${f#"$R"/}"
      mkdir -p ".gpu/real/$(dirname "$rel")"
      cp "$f" ".gpu/real/$rel"
    done
    du -sh .gpu/real
    ;;
  generator-play)
    # torch only: runs before (or without) the warp staging. The shipped model and the Table-1 size,
    # 64 candidates, a 3-minute map; the TorchSaber scorer once warp is importable.
    nvidia-smi --query-gpu=name,driver_version --format=csv,noheader || true
    { timeout 60 python3 benchmarks/generator_play.py --device cuda --model models/generator --maps 1 8 32 2>&1
      timeout 60 python3 benchmarks/generator_play.py --device cuda --maps 1 8 2>&1
      if python3 -c "import warp" 2>/dev/null; then
        timeout 60 python3 benchmarks/generator_play.py --device cuda --model models/generator --scorer torchsaber --maps 1 8 2>&1
      fi; } | grep -v "^Module" > "$OUT/generator_play.txt" || true
    grep "^|\|^#" "$OUT/generator_play.txt" || true
    ;;
  measure-physics)
    timeout 200 python3 benchmarks/population_cost.py --device cuda --maps 5 --lookaheads 2,1 --seeds 2 --batch 64 \
      --study-map-s 180 --out "$OUT/population_cost_gpu.json" 2>&1 | grep -v "^Module" > "$OUT/population_cost_gpu.txt" || true
    tail -n 9 "$OUT/population_cost_gpu.txt"
    timeout 150 python3 benchmarks/tracker_speed.py --device cuda --nworlds 1024,4096,16384,32768 --steps 40 \
      --testspeed-nstep 200 --json "$OUT/tracker_speed.json" 2>&1 | grep -v "^Module" > "$OUT/tracker_speed.txt" || true
    tail -n 16 "$OUT/tracker_speed.txt"
    ;;
  measure)
    bash "$0" generator-play
    bash "$0" measure-physics
    ;;
  tracker)
    mkdir -p "$OUT/run"
    if [ -f .gpu/tracker_run/ckpt_latest.pt ]; then cp .gpu/tracker_run/* "$OUT/run/"; fi
    python3 benchmarks/tracker_gpu_train.py --out "$OUT/run" --seconds "${2:-420}" --nworld 4096 \
      --init models/tracker/policy.pt --motions 32 --players 96 --real-train "$TRAIN_REAL" --chunk 10 \
      --eval-motions 8 --eval-players 12 --real-eval "$EVAL_REAL" --eval-chunks-per-recording 3 \
      2>&1 | tee "$OUT/run/log.txt" | grep -v "^iteration=" || true
    rm -f "$OUT/run/metrics.jsonl.tmp"
    ;;
  tracker-eval)
    mkdir -p "$OUT/run"
    init=models/tracker/policy.pt
    if [ -f .gpu/tracker_run/policy.pt ]; then init=.gpu/tracker_run/policy.pt; fi
    python3 benchmarks/tracker_gpu_train.py --out "$OUT/run" --seconds 0 --init "$init" \
      --eval-motions 8 --eval-players 12 --real-eval "$EVAL_REAL" --eval-chunks-per-recording 3
    ;;
  generator)
    mkdir -p "$OUT/gen"
    resume=()
    if [ -d .gpu/gen/run ]; then resume=(--resume-from .gpu/gen/run); fi
    python3 benchmarks/generator_gpu_train.py train --corpus .gpu/gen/corpus.pkl.gz --out "$OUT/gen" \
      --preset paper --seconds "${2:-360}" --eval-candidates 64 --eval-difficulties 5 "${resume[@]}" \
      2>&1 | tee "$OUT/gen/log.txt"
    ;;
  speed)
    timeout 300 python3 benchmarks/tracker_speed.py --device cuda --nworlds 1024,4096,8192,16384,32768 \
      --json "$OUT/tracker_speed.json" | tee "$OUT/tracker_speed.txt"
    timeout 200 python3 benchmarks/generator_play.py --device cuda --maps 1 8 32 | tee "$OUT/generator_play.txt"
    ;;
  population)
    timeout 500 python3 benchmarks/population_cost.py --device cuda --maps 5 --lookaheads 2,1 --seeds 2 \
      --batch 64 --study-map-s 180 --out "$OUT/population_cost_gpu.json" | tee "$OUT/population_cost_gpu.txt"
    ;;
  *)
    echo "unknown step $step" >&2
    exit 2
    ;;
esac

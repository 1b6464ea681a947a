#!/usr/bin/env bash
# The GPU runs the project's measurements and training need, each one command of a few minutes on a
# bare CUDA machine (a CUDA torch plus warp-lang, mujoco and mujoco-warp importable; see the README's
# "GPU machines"). Every step writes its results under $OUT as they come (JSON result files rewritten
# after every row, plus the log of each sub-step), so a machine taken back mid-run loses nothing
# already measured; copy the JSON files into benchmarks/results/ to commit them. A failed sub-step is
# reported, the next one still runs, and the script exits 1 at the end.
#
#   OUT=/tmp/out bash benchmarks/gpu_runs.sh STEP
#
# Steps:
#   measure-generator   the generator's 3-minute map with 64 candidates (torch only, so it can run
#                       before warp is installed): shipped model x 1/8/32 rollouts, Table-1 size x 1/8,
#                       and with the TorchSaber scorer when warp is importable -> generator_play_cuda.json
#   measure-torchsaber  TorchSaber Warp kernels vs the torch reference and torch.compile of it, chunk and
#                       song workloads, warp == reference check on the GPU -> torchsaber_speed_cuda.json
#   measure-tracker     our humanoid's physics steps/s through the project's backend vs mujoco_warp
#                       testspeed's humanoid, 1024-32768 worlds, and the tracking env -> tracker_speed_cuda.json
#   measure-population  playtest runs per GPU-hour (kinematic, physics, heavy hands; physics batched over
#                       MuJoCo Warp worlds) and the paper's 400 x 60 study cost -> population_cost_cuda.json
#   measure-physics     measure-torchsaber then measure-tracker; measure: all four
#   stage-real          (on the development machine) copy the real replays the tracker steps use into
#                       .gpu/real (ignored by git; carry it to the device)
#   tracker [SECONDS]   fine-tune the shipped tracker policy on scripted plays of all skills, synthetic
#                       swings, chunks of 3 real replays (as recorded and 1.2x faster) and scripted
#                       expert / intermediate plays of 2 real Expert+ maps, PD targets one frame
#                       ahead of the reference, then evaluate on held-out plays and the 3
#                       other replays with hands x1 and x20 (and Fig. 3 scores). Resumes from
#                       .gpu/tracker_run when a previous run's files are put there. Default 420 s.
#   tracker-loop [SECONDS]  the same fine-tune with the deployed controller in the loop: online arm
#                       IK (batched on the GPU, the policy's arm residual off) and the balance feedback
#                       at the settings `robosaber track` uses, episodes ending at 0.5 m (head) and 1 m
#                       (sabers), as `robosaber track` resets. Resumes from
#                       .gpu/tracker_loop_run. Default 420 s; REAL_SPEEDS (default 1.0,1.2) sets the
#                       playback speeds of the real training chunks; CROUCH_EVERY_S (unset: none) adds
#                       plays of the training maps with a crouch wall every that many seconds.
#   tracker-eval        evaluate .gpu/tracker_run/policy.pt (or the shipped policy) only.
#   generator [SECONDS] train the Table-1 generator on a corpus exported beforehand
#                       (`python -m experiments.generator_gpu_train export --lake ./lake --out
#                       .gpu/gen/corpus.pkl.gz`), resuming from .gpu/gen/run when present, then play the
#                       held-out maps with 64 candidates vs argmax.
#   generator-scripted [SECONDS]  fine-tune INIT (default the shipped generator) on 16 x 150 scripted plays
#                       generated on the machine, STYLED (default 0.8) of them in drawn map styles
#                       (LR, default 3e-4); evaluate the result here with
#                       experiments.generator_eval. Default 330 s.
set -euo pipefail
cd "$(dirname "$0")/.."
: "${OUT:?set OUT, the folder results go to}"
mkdir -p "$OUT"
# the project and the benchmarks' helpers importable without installing the package
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
export GIT_COMMIT="${GIT_COMMIT:-$(git rev-parse --short HEAD 2>/dev/null || echo unknown)}"
if [ -z "${REAL_DATA:-}" ] && [ -d .gpu/real ] && [ "${1:-}" != stage-real ]; then REAL_DATA=.gpu/real; fi
R="${REAL_DATA:-../shared/data/real}"
TRAIN_REAL="$R/metaguard-simsaber/bang/replay.bsor,$R/metaguard-simsaber/naughty-little-demon/replay.bsor,$R/metaguard-xror/sample2.bsor"
EVAL_REAL="$R/metaguard-simsaber/as-it-was/replay.bsor,$R/metaguard-simsaber/king-for-a-day/replay.bsor,$R/metaguard-xror/sample1.bsor"
# real Expert+ maps the scripted players play for training (king-for-a-day's map stays held out)
TRAIN_MAPS="$R/metaguard-simsaber/bang/map,$R/metaguard-simsaber/naughty-little-demon/map"
failed=()
# run_step NAME SECONDS CMD...: run CMD under a time cap, its output to $OUT/NAME.txt (and the
# terminal, without Warp's per-module compile lines); a failure is remembered, the next step still runs
run_step() {
  local name=$1 cap=$2 rc; shift 2
  echo "== $name (cap ${cap}s): $*"
  set +e
  timeout "$cap" "$@" 2>&1 | grep --line-buffered -v "^Module" | tee "$OUT/$name.txt"
  rc=${PIPESTATUS[0]}
  set -e
  if [ "$rc" -ne 0 ]; then echo "== $name FAILED (exit $rc)"; failed+=("$name"); fi
}
step="${1:?usage: gpu_runs.sh stage-real | measure-generator | measure-torchsaber | measure-tracker | measure-population | measure-physics | measure | tracker [SECONDS] | tracker-eval | generator [SECONDS] | generator-scripted [SECONDS] | speed | population}"

case "$step" in
  stage-real)
    # exactly the files TRAIN_REAL and EVAL_REAL name and the TRAIN_MAPS folders, at the same paths under .gpu/real
    for f in ${TRAIN_REAL//,/ } ${EVAL_REAL//,/ } ${TRAIN_MAPS//,/ }; do
      rel="${f#"$R"/}"
      mkdir -p ".gpu/real/$(dirname "$rel")"
      cp -r "$f" ".gpu/real/$rel"
    done
    du -sh .gpu/real
    ;;
  generator-play|measure-generator)
    # torch only: runs before (or without) the warp staging. The shipped model and the Table-1 size,
    # 64 candidates, a 3-minute map; the TorchSaber scorer once warp is importable.
    nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
    J="$OUT/generator_play_cuda.json"
    run_step generator_shipped 150 python3 -m benchmarks.generator_play --device cuda --model models/generator --maps 1 8 32 --json "$J"
    run_step generator_table1 120 python3 -m benchmarks.generator_play --device cuda --maps 1 8 --json "$J"
    if python3 -c "import warp" 2>/dev/null; then
      run_step generator_ts 150 python3 -m benchmarks.generator_play --device cuda --model models/generator --scorer torchsaber --maps 1 8 --json "$J"
    fi
    ;;
  measure-torchsaber)
    run_step torchsaber 240 python3 -m benchmarks.torchsaber_speed --device cuda --check --json "$OUT/torchsaber_speed_cuda.json"
    ;;
  measure-tracker)
    run_step tracker_speed 300 python3 -m benchmarks.tracker_speed --device cuda --nworlds 1024,4096,8192,16384,32768 \
      --steps 40 --testspeed-nstep 1000 --json "$OUT/tracker_speed_cuda.json"
    ;;
  measure-population)
    run_step population 300 python3 -m benchmarks.population_cost --device cuda --maps 5 --lookaheads 2,1 --seeds 2 --batch 64 \
      --study-map-s 180 --out "$OUT/population_cost_cuda.json"
    ;;
  measure-physics)
    bash "$0" measure-torchsaber || failed+=(measure-torchsaber)
    bash "$0" measure-tracker || failed+=(measure-tracker)
    ;;
  measure)
    bash "$0" measure-generator || failed+=(measure-generator)
    bash "$0" measure-physics || failed+=(measure-physics)
    bash "$0" measure-population || failed+=(measure-population)
    ;;
  tracker)
    mkdir -p "$OUT/run"
    if [ -f .gpu/tracker_run/ckpt_latest.pt ]; then cp .gpu/tracker_run/* "$OUT/run/"; fi
    python3 -m experiments.tracker_gpu_train --out "$OUT/run" --seconds "${2:-420}" --nworld 4096 \
      --init models/tracker/policy.pt --motions 32 --players 96 --real-train "$TRAIN_REAL" --chunk 10 \
      --real-speeds 1.0,1.2 --map-train "$TRAIN_MAPS" --ref-lead-frames 1 \
      --eval-motions 8 --eval-players 12 --real-eval "$EVAL_REAL" --eval-chunks-per-recording 3 \
      2>&1 | tee "$OUT/run/log.txt" | grep -v "^iteration="
    rm -f "$OUT/run/metrics.jsonl.tmp"
    ;;
  tracker-loop)
    mkdir -p "$OUT/run"
    if [ -f .gpu/tracker_loop_run/ckpt_latest.pt ]; then cp .gpu/tracker_loop_run/* "$OUT/run/"; fi
    python3 -m experiments.tracker_gpu_train --out "$OUT/run" --seconds "${2:-420}" --nworld 4096 \
      --init models/tracker/policy.pt --motions 32 --players 96 --real-train "$TRAIN_REAL" --chunk 10 \
      --real-speeds "${REAL_SPEEDS:-1.0,1.2}" --map-train "$TRAIN_MAPS" --ref-lead-frames 1 \
      ${CROUCH_EVERY_S:+--map-train-crouch-every-s "$CROUCH_EVERY_S"} \
      --arm-ik-iters 3 --arm-ik-predict-s 0.0667 --arm-ik-max-dev-rad 0.3 --no-arm-ik-residual \
      --balance-gain 2 --balance-deadband-m 0.05 --balance-back-deadband-m 0 --balance-back-gain 4 \
      --term-dist-m 0.5 --term-dist-hands-m 1.0 --eval-motions 0 --eval-players 0 \
      2>&1 | tee "$OUT/run/log.txt" | grep -v "^iteration="
    rm -f "$OUT/run/metrics.jsonl.tmp"
    ;;
  tracker-eval)
    mkdir -p "$OUT/run"
    init=models/tracker/policy.pt
    if [ -f .gpu/tracker_run/policy.pt ]; then init=.gpu/tracker_run/policy.pt; fi
    python3 -m experiments.tracker_gpu_train --out "$OUT/run" --seconds 0 --init "$init" \
      --eval-motions 8 --eval-players 12 --real-eval "$EVAL_REAL" --eval-chunks-per-recording 3
    ;;
  generator)
    mkdir -p "$OUT/gen"
    resume=()
    if [ -d .gpu/gen/run ]; then resume=(--resume-from .gpu/gen/run); fi
    python3 -m experiments.generator_gpu_train train --corpus .gpu/gen/corpus.pkl.gz --out "$OUT/gen" \
      --preset paper --seconds "${2:-360}" --eval-candidates 64 --eval-difficulties 5 "${resume[@]}" \
      2>&1 | tee "$OUT/gen/log.txt"
    ;;
  generator-scripted)
    # fine-tune a generator (INIT, default the shipped one) on scripted plays made here: 16 streams x
    # 150 plays of 40 s on procedural maps of every difficulty (scripted_data), built once per machine
    mkdir -p "$OUT/gen"
    C=/tmp/scripted_corpus.pkl.gz
    [ -f "$C" ] || python3 -m experiments.generator_gpu_train export-scripted --count 150 --seeds "$(seq -s, 0 15)" \
      --workers "$(nproc)" --duration 40 --styled-share "${STYLED:-0.8}" --out "$C"
    python3 -m experiments.generator_gpu_train train --corpus "$C" --out "$OUT/gen" --init-from "${INIT:-models/generator/generator.pt}" \
      --set samples_per_batch=32 --set segments_per_batch=256 --set shuffle_buffer=4096 --set lr="${LR:-3e-4}" \
      --set log_every=100 --set val_every=100000 --set ss_start_step=0 --set ss_end_step=1 --set ss_max_prob=0.5 \
      --seconds "${2:-330}" --chunk-steps 1000 --eval-difficulties 0 2>&1 | tee "$OUT/gen/log.txt"
    rm -f "$OUT"/gen/step_*.pt
    ;;
  *)
    echo "unknown step $step" >&2
    exit 2
    ;;
esac
if [ ${#failed[@]} -gt 0 ]; then
  echo "failed steps: ${failed[*]}" >&2
  exit 1
fi

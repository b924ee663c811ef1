#!/usr/bin/env bash
# The CUDA path and the recipe questions in one run that fits in 9 minutes on one H100:
#   1. the classic renderer on the GPU's EGL and Filament on its Vulkan (bench/render.py);
#   2. a paper-scale training smoke: 256 x 256, width 1.0, C = 1280, bf16, samples/s beside
#      the bare loop (bench/train.py);
#   3. a 1-GPU torchrun with nccl (DDP on CUDA);
#   4. the lever ablation (bench/levers.py): ref (paper decoder), +skip, +class weights,
#      +5x frames (four more harbour seeds), 3 seeds each, baseline at the default scale's
#      size and network (128 x 160, width 0.5, C = 256) and batch 4, 300 steps a run;
#   5. one --paper-scale pair: baseline and mp-pose, each with the paper's decoder and with
#      skips (256 x 256, width 1.0, C = 1280, bf16, batch 4), on a 1000-frame pose render.
# Data is rendered on the machine (classic on EGL), never carried. Every stage has its own
# timeout, so a slow stage costs its share and no more: the timeouts add up to 500 s, and the
# wheels install and nvidia-smi take ~20 s before them.
#
# Budget (per-step costs on an H100 are estimates, not measured: no GPU has been lent yet).
# How: a step's work counted by hand (a 256 x 256 step at width 1.0 is ~200 GFLOP, 3/4 of it
# the decoder's transposed convolutions; a 128 x 160 step at width 0.5 ~15 GFLOP), against
# ~1,200 kernel launches a step (forward, backward, foreach Adam) at 5-10 us each, and the
# loader's CPU cost measured here (a 128 x 160 frame of 5 cameras reads in ~10 ms):
# a 128 x 160 step of 4 frames x 5 robots at width 0.5 is launch-bound, about 25 ms with the
# loader's 4 workers keeping up (a frame reads in ~10 ms of CPU), so 12 runs x 300 steps are
# ~90 s plus ~3 s start and test per run: ~130 s (timeout 160). A 256 x 256 step at width
# 1.0 in bf16 is ~45 ms: 4 runs x 600 steps ~110 s plus start and test (timeout 150).
# Rendering 5 x 200 frames at 128 x 160 and 1000 at 256 x 256 with 8 workers is bounded by
# gzip (~5 ms a camera): ~40 s (timeout 60).
#
# The GPU machine has PyTorch but not MuJoCo: prepare the wheels here first with
#   bash bench/gpu.sh --wheels        (downloads them into bench/wheels/, git-ignored)
# and carry bench/wheels to the machine. Usage there: bash bench/gpu.sh
# CPU rehearsal of every stage end to end, tiny (what CI runs): bash bench/gpu.sh --rehearse
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
MODE=${1:-gpu}
if [ "$MODE" = "--wheels" ]; then
  pip download --only-binary=:all: --python-version 3.12 --platform manylinux2014_x86_64 \
    --platform manylinux_2_28_x86_64 -d bench/wheels mujoco==4.0.1 shapely h5py tqdm
  exit 0
fi
export PYTHONPATH=$PWD MUJOCO_GL=egl
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ "$MODE" = "--rehearse" ]; then
  DEV=cpu; WORKERS=0; RWORKERS=1
  RENDER=(--frames 2 --height 48 --width 64 --renderers classic)
  SMOKE=(--tiny)
  FRAMES=12; SIZE=(--height 32 --width 40); PFRAMES=12; PSIZE=(--height 32 --width 40)
  SEEDS=(0 1); STEPS=2; PSTEPS=2
  NET=(--width-mult 0.25 --feature-channels 16 --decoder-channels 8 8 8 8 8)
  PNET=("${NET[@]}")
  RUN=(--epochs 1 --steps-per-epoch 1 --width-mult 0.25 --feature-channels 16
       --decoder-channels 8,8,8,8,8)
  BF16=()
  echo "== rehearsal on the CPU: every stage, tiny"
else
  DEV=cuda; WORKERS=4; RWORKERS=8
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  $PY -m pip install -q --no-index --find-links bench/wheels mujoco==4.0.1 shapely 2>&1 | tail -2
  $PY -m pip install -q --no-deps --no-build-isolation -e . 2>&1 | tail -2
  RENDER=(--frames 20)
  SMOKE=(--device cuda --size 256 256 --width-mult 1.0 --feature-channels 1280
         --precision bf16 --steps 100 --no-memory)
  FRAMES=200; SIZE=(--height 128 --width 160); PFRAMES=1000; PSIZE=(--height 256 --width 256)
  SEEDS=(0 1 2); STEPS=300; PSTEPS=600
  NET=(--width-mult 0.5 --feature-channels 256 --decoder-channels 128 64 32 16 16)
  PNET=(--width-mult 1.0 --feature-channels 1280 --decoder-channels 256 128 64 32 16)
  RUN=(--epochs 1)
  BF16=(--precision bf16)
fi

# stage SECONDS NAME COMMAND...: on the GPU a stage that fails or runs out of its time is
# reported and the next one runs; in the rehearsal every stage must pass (CI fails otherwise).
# Commands inside a stage run through `t`, which gives each what is left of the stage's time.
stage() {
  local limit=$1 name=$2; shift 2
  echo "== $name"
  DEADLINE=$((SECONDS + limit))
  if [ "$MODE" = "--rehearse" ]; then
    "$@"
  else
    "$@" || echo "$name: failed or timed out (limit $limit s)"
  fi
}
t() {
  if [ "$MODE" = "--rehearse" ]; then "$@"; return; fi
  local left=$((DEADLINE - SECONDS))
  [ "$left" -gt 0 ] || return 124
  timeout "$left" "$@"
}
render() {  # DIR SEED FRAMES SIZE...: a pose render, classic on EGL
  local dir=$1 seed=$2 frames=$3; shift 3
  t $PY -m simgen render --formation pose --renderer classic --seed "$seed" --frames "$frames" \
    --frames-per-shard $((frames / 10)) "$@" --out "$dir" --no-progress --workers "$RWORKERS" \
    >/dev/null
}
lever_data() {
  for s in 0 1 2 3 4; do render "$tmp/pose-$s" "$s" "$FRAMES" "${SIZE[@]}" || return; done
  render "$tmp/paper" 0 "$PFRAMES" "${PSIZE[@]}"
}
render_bench() { t $PY bench/render.py "${RENDER[@]}" | tail -1; }
train_bench() { t $PY bench/train.py "${SMOKE[@]}" | tail -1; }
torchrun_smoke() {
  t $PY -m simgen render --renderer classic --frames 8 --frames-per-shard 2 --height 32 \
    --width 40 --out "$tmp/d" --no-progress --workers 1 >/dev/null || return
  t $PY -m torch.distributed.run --nproc_per_node 1 -m train --data "$tmp/d" --model mp \
    --task both --device "$DEV" "${RUN[@]}" --out "$tmp/run" --no-progress | tail -2
}
MORE=()
for s in 1 2 3 4; do MORE+=(--more "$tmp/pose-$s"); done

stage 45 "render (classic on EGL, filament on Vulkan): bench/render.py ${RENDER[*]}" render_bench
stage 50 "training smoke beside the bare loop: bench/train.py ${SMOKE[*]}" train_bench
stage 35 "torchrun, 1 process (nccl on CUDA, gloo in the rehearsal)" torchrun_smoke
stage 60 "lever data: pose x 5 harbour seeds ($FRAMES frames), pose at paper size ($PFRAMES)" \
  lever_data
stage 160 "lever ablation: ref, +skip, +class weights, +5x frames; seeds ${SEEDS[*]}" \
  t $PY bench/levers.py --data "$tmp/pose-0" "${MORE[@]}" --device "$DEV" \
  --arms ref skip class-weights 5x-frames --seeds "${SEEDS[@]}" --steps "$STEPS" \
  --batch-size 4 --workers "$WORKERS" "${NET[@]}"
stage 150 "paper-scale pair: baseline and mp-pose, paper decoder and skip; $PSTEPS steps" \
  t $PY bench/levers.py --data "$tmp/paper" --device "$DEV" --arms ref skip \
  --models baseline mp-pose --seeds 0 --steps "$PSTEPS" --batch-size 4 --lr 2e-4 \
  --workers "$WORKERS" "${BF16[@]}" "${PNET[@]}"
echo "== done"

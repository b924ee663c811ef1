#!/usr/bin/env bash
# The CUDA path in one run that fits in 8 minutes on one GPU machine (prints its figures):
#   1. the classic renderer on the GPU's EGL and Filament on its Vulkan (bench/render.py);
#   2. a paper-scale training smoke: 256 x 256, width 1.0, C = 1280, AMP (bf16), a few hundred
#      steps, samples/s (bench/train.py);
#   3. a 1-GPU torchrun with nccl (DDP on CUDA).
# The GPU machine has PyTorch but not MuJoCo: prepare the wheels here first with
#   bash bench/gpu.sh --wheels        (downloads them into bench/wheels/, git-ignored)
# and carry bench/wheels to the machine. Usage there: bash bench/gpu.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ "${1:-}" = "--wheels" ]; then
  pip download --only-binary=:all: --python-version 3.12 --platform manylinux2014_x86_64 \
    --platform manylinux_2_28_x86_64 -d bench/wheels mujoco==4.0.1 shapely h5py tqdm
  exit 0
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
$PY -m pip install -q --no-index --find-links bench/wheels mujoco==4.0.1 shapely 2>&1 | tail -2
$PY -m pip install -q --no-deps --no-build-isolation -e . 2>&1 | tail -2
export PYTHONPATH=$PWD
echo "== render (classic on EGL, filament on Vulkan), 240 x 320, 40 frames"
MUJOCO_GL=egl timeout 240 $PY bench/render.py --frames 40 | tail -1
echo "== paper-scale training smoke (256 x 256, width 1.0, C = 1280, bf16, CUDA)"
timeout 180 $PY bench/train.py --device cuda --size 256 256 --width-mult 1.0 \
  --feature-channels 1280 --precision bf16 --steps 200 --no-memory | tail -1
echo "== torchrun, 1 GPU, nccl"
tmp=$(mktemp -d)
$PY -m simgen render --renderer classic --frames 20 --frames-per-shard 5 --height 128 \
  --width 160 --out "$tmp/d" --no-progress
timeout 120 torchrun --nproc_per_node 1 -m train --data "$tmp/d" --model mp --task both \
  --device cuda --epochs 1 --out "$tmp/run" --no-progress | tail -2

#!/usr/bin/env bash
# Every GPU question in one device call of <= 9 minutes on the lent machine as it is (device
# notes: its venv's Python 3.12.3 with torch 2.11.0+cu130 and numpy 2.5.2, no MuJoCo,
# no EGL or Vulkan loader, no network, a venv that may be read-only; bench/gpu/device-packages.txt
# is its package list, with the date). Three modes:
#
#   bash bench/gpu.sh --prepare    here, with the network: the cp312 wheels the machine lacks
#                                  (bench/gpu/wheels/, --no-deps each) and the Debian loaders
#                                  (bench/gpu/debs/), both git-ignored; prints the device call
#   bash bench/gpu.sh              there (the printed call): unpacks the loaders, installs the
#                                  wheels with --target + PYTHONPATH, points Vulkan and EGL at
#                                  the NVIDIA files, runs the stages below under `timeout`; all
#                                  output to $OUT/gpu.log, one JSON line a stage to $OUT/gpu.jsonl
#   bash bench/gpu.sh --rehearse   CI (tests/test_bench_smoke.py): proves the carried set
#                                  complete (a --no-index --no-deps --target install under
#                                  Python 3.12, every requirement met there or by the device
#                                  list, < 64 MiB carried), checks every torch name the code uses
#                                  against torch 2.11 (bench/gpu/torch_api.py: statically; no
#                                  2.11 CPU build is on PyPI) and runs every stage tiny on the CPU
#
# Stages and their budgets on the GPU (seconds; 520 in all, ~20 s of setup before them; each
# under `timeout`, a cut stage keeps what it printed and the next one runs). The budgets are
# estimates (no GPU has been lent yet): counted from this CPU's figures and the H100's rates.
#   preflight  60  versions, nvidia-smi, the Vulkan and EGL drivers (fails the run if either
#                  renderer would draw on lavapipe/llvmpipe), a classic and a Filament frame, a
#                  CUDA training step (bench/gpu/preflight.py)
#   render    100  classic on EGL, Filament on Vulkan; 240 x 320 and 480 x 640, 5 cameras,
#                  1 and 8 workers (bench/gpu/render_fps.py); this CPU's figure: docs/performance.md
#   data       50  pose, 200 frames at 128 x 160 (classic), its noisy twin (simgen corrupt
#                  --noisy 2), 48 frames at 256 x 256: the real gzip HDF5 shards used below
#   train     130  mp-pose at the default scale (fp32, 4 workers) and at paper scale (256 x 256,
#                  width 1.0, C = 1280, bf16, channels-last), each beside the bare loop, and the
#                  loader's frames/s from those shards with 0-8 workers (bench/train.py)
#   torchrun   30  a 1-GPU torchrun of simgen train with nccl
#   control   150  the 2 x 2 control: baseline and mp-pose trained on clean or on clean plus
#                  noisy frames (bench/levers.py --arms skip noisy), seeds 0 1 2, 150 steps,
#                  tested on the clean test split (the science issue's held-out split: not yet)
set -uo pipefail
cd "$(dirname "$0")/.."
MODE=${1:-gpu}
G=bench/gpu

if [ "$MODE" = "--prepare" ]; then
  set -e
  PYHERE=${PYTHON:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python3)}
  "$PYHERE" $G/carried.py prepare
  lists=$(mktemp -d)  # apt's lists of amd64, apart from the machine's own
  mkdir -p $G/debs "$lists/partial"
  o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64
     -oDir::State::Lists="$lists")
  apt-get "${o[@]}" update -qq
  (cd $G/debs && apt-get "${o[@]}" download -qq libvulkan1 libegl1 libglvnd0 libopengl0 \
    libgl1 libglx0 libgles2 2>&1 | grep -v "unsandboxed" || true)
  mib=$("$PYHERE" $G/carried.py size | awk '{printf "%.1f", $1 / 1048576}')
  cmd='bash bench/gpu.sh'
  echo "carried: $mib MiB of 64 (working tree + $G/wheels + $G/debs)"
  echo "device call (run): carry=[\"$G/wheels\", \"$G/debs\"] timeout_s=600 command=\"$cmd\""
  echo "(command: ${#cmd} characters of 2,000; the log and JSON lines come back in \$OUT)"
  exit 0
fi

if [ "$MODE" = "--rehearse" ]; then
  PY=${PYTHON:-python3}
  OUT=${OUT:-$(mktemp -d)}
  mkdir -p "$OUT"
  export OUT
  [ -n "$(ls $G/wheels/*.whl 2>/dev/null)" ] && [ -n "$(ls $G/debs/*.deb 2>/dev/null)" ] \
    || bash bench/gpu.sh --prepare >/dev/null || { echo "--prepare failed"; exit 1; }
else
  PY=python3
  OUT=${OUT:-$(mktemp -d)}  # the device tool sets $OUT
  mkdir -p "$OUT"
  export OUT
  exec > >(tee -a "$OUT/gpu.log") 2>&1
  # The loaders, as the device notes say (dpkg -x into /, then ldconfig); a read-only / falls
  # back to a folder of their own on LD_LIBRARY_PATH.
  gl=$(mktemp -d)
  for f in $G/debs/*.deb; do dpkg-deb -x "$f" / 2>/dev/null || dpkg-deb -x "$f" "$gl"; done
  [ -d "$gl/usr" ] && export LD_LIBRARY_PATH=$gl/usr/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}
  ldconfig 2>/dev/null
  nv=/usr/local/nvidia/share
  icd=$(ls $nv/vulkan/icd.d/nvidia_icd*.json /usr/share/vulkan/icd.d/nvidia_icd*.json \
        /etc/vulkan/icd.d/nvidia_icd*.json 2>/dev/null | head -1)
  egl=$(ls $nv/glvnd/egl_vendor.d/*nvidia*.json /usr/share/glvnd/egl_vendor.d/*nvidia*.json \
        2>/dev/null | head -1)
  # Only NVIDIA's: a visible lavapipe could be the device Filament picks.
  export VK_ICD_FILENAMES=$icd VK_DRIVER_FILES=$icd __EGL_VENDOR_LIBRARY_FILENAMES=$egl
  site=$(mktemp -d)  # the carried wheels, beside the machine's (maybe read-only) venv
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target "$site" $G/wheels/*.whl 2>&1 | grep -v -i "warning" | tail -3
  export PYTHONPATH=$PWD:$site${PYTHONPATH:+:$PYTHONPATH}
fi
export PYTHONUNBUFFERED=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl PY
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
export tmp

if [ "$MODE" = "--rehearse" ]; then
  echo "== rehearsal on the CPU: the carried set, torch 2.11's names, every stage tiny"
  export DEV=cpu WORKERS=0 RWORKERS=1 PREFLIGHT=""
  RENDER="--renderers classic --sizes 32x40 --workers 1 2 --frames-per-worker 1 --shard 1"
  DATA_FRAMES=10 DATA_SIZE="--height 32 --width 40" PAPER_FRAMES=4 PAPER_SIZE="--height 32 --width 40"
  TRAIN="--tiny --loader-workers 0 1 --loader-frames 8"
  PAPER="--tiny --precision bf16"
  RUN="--epochs 1 --steps-per-epoch 1 --width-mult 0.25 --feature-channels 16 --decoder-channels 8,8,8,8,8"
  CONTROL="--seeds 0 --steps 2 --epoch-steps 1 --width-mult 0.25 --feature-channels 16 --decoder-channels 8 8 8 8 8"
  export RENDER DATA_FRAMES DATA_SIZE PAPER_FRAMES PAPER_SIZE TRAIN PAPER RUN CONTROL
else
  echo "== GPU run: $(date -u +%FT%TZ)"
  export DEV=cuda WORKERS=4 RWORKERS=8 PREFLIGHT=--gpu
  RENDER="--renderers classic,filament --sizes 240x320 480x640 --workers 1 8"
  DATA_FRAMES=200 DATA_SIZE="--height 128 --width 160" PAPER_FRAMES=48 PAPER_SIZE="--height 256 --width 256"
  TRAIN="--device cuda --steps 30 --frames 8 --no-memory --workers 4 --loader-workers 0 2 4 8 --loader-frames 96"
  PAPER="--device cuda --steps 20 --frames 8 --no-memory --workers 4 --size 256 256 --width-mult 1.0 --feature-channels 1280 --decoder-channels 256 128 64 32 16 --precision bf16 --memory-format channels_last --loader-workers 0 4 8 --loader-frames 48"
  RUN="--epochs 1 --steps-per-epoch 20"
  CONTROL="--seeds 0 1 2 --steps 150 --epoch-steps 50 --batch-size 4 --width-mult 0.5 --feature-channels 256 --decoder-channels 128 64 32 16 16"
  export RENDER DATA_FRAMES DATA_SIZE PAPER_FRAMES PAPER_SIZE TRAIN PAPER RUN CONTROL
fi

# stage BUDGET NAME FUNCTION: runs FUNCTION under `timeout BUDGET` (output shown as it comes and
# kept in $tmp/NAME.log), then appends one JSON line to $OUT/gpu.jsonl: budget, seconds, exit
# status, the stage's last JSON line (its figures) and its last lines. In the rehearsal a stage
# that fails fails the run (CI); on the GPU the next stage runs.
FAILED=0
stage() {
  local budget=$1 name=$2 fn=$3 t0=$SECONDS rc
  echo "== $name (budget ${budget} s)"
  timeout -k 5 "$budget" bash -c "$fn" 2>&1 | tee "$tmp/$name.log"
  rc=${PIPESTATUS[0]}
  $PY - "$name" "$budget" "$((SECONDS - t0))" "$rc" "$tmp/$name.log" >>"$OUT/gpu.jsonl" <<'EOF'
import json, sys
name, budget, seconds, rc, log = sys.argv[1:]
lines = open(log, errors="replace").read().splitlines()
result = None
for line in reversed(lines):
    try:
        result = json.loads(line)
        break
    except ValueError:
        pass
status = "ok" if rc == "0" else "timeout" if rc in ("124", "137") else "failed"
print(json.dumps({"stage": name, "status": status, "rc": int(rc), "budget_s": int(budget),
                  "seconds": int(seconds), "result": result, "tail": lines[-6:]}))
EOF
  if [ "$rc" != 0 ]; then
    echo "$name: failed or timed out (exit $rc, budget $budget s)"
    FAILED=1
    [ "$MODE" = "--rehearse" ] && exit 1
  fi
}
carried() { $PY $G/carried.py check && $PY $G/torch_api.py; }
preflight() { $PY $G/preflight.py $PREFLIGHT; }
render_bench() { $PY $G/render_fps.py $RENDER; }
render_pose() {  # DIR SEED FRAMES SIZE...: a pose render, classic on EGL
  local dir=$1 seed=$2 frames=$3; shift 3
  $PY -m simgen render --formation pose --renderer classic --seed "$seed" --frames "$frames" \
    --frames-per-shard $(( frames / 10 > 0 ? frames / 10 : 1 )) "$@" --out "$dir" \
    --no-progress --workers "$RWORKERS" >/dev/null
}
data() {
  render_pose "$tmp/clean" 0 "$DATA_FRAMES" $DATA_SIZE &&
  $PY -m simgen corrupt "$tmp/clean" --noisy 2 --out "$tmp/noisy" --workers "$RWORKERS" \
    --no-progress --quiet &&
  render_pose "$tmp/paper" 1 "$PAPER_FRAMES" $PAPER_SIZE &&
  du -sh "$tmp/clean" "$tmp/noisy" "$tmp/paper"
}
train_bench() {
  $PY bench/train.py --data "$tmp/clean" $TRAIN | tail -1 &&
  $PY bench/train.py --data "$tmp/paper" $PAPER | tail -1
}
torchrun_smoke() {
  $PY -m torch.distributed.run --nproc_per_node 1 -m train --data "$tmp/clean" --model mp \
    --task both --device "$DEV" $RUN --out "$tmp/run" --no-progress | tail -2
}
control() {
  $PY bench/levers.py --data "$tmp/clean" --more "$tmp/noisy" --arms skip noisy \
    --models baseline mp-pose --device "$DEV" --workers "$WORKERS" $CONTROL
}
export G MODE
export -f render_pose carried preflight render_bench data train_bench torchrun_smoke control

[ "$MODE" = "--rehearse" ] && stage 120 carried carried
stage 60 preflight preflight
[ "$FAILED" = 1 ] && echo "preflight failed: the figures after it would not be the GPU's"
stage 100 render render_bench
stage 50 data data
stage 130 train train_bench
stage 30 torchrun torchrun_smoke
stage 150 control control
echo "== done ($SECONDS s; JSON lines: $OUT/gpu.jsonl)"

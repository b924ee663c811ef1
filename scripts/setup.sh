#!/usr/bin/env bash
# Install simgen with the trainer and test tools into ./.venv (created if missing).
# torch is pinned first to the CPU build 2.13.0: a bare `torch` requirement with no torch
# installed would pull a multi-GB CUDA build. The project then asks for torch>=2.1,<3,
# which 2.13.0 satisfies, so nothing more is fetched.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
PIP=(.venv/bin/python -m pip --disable-pip-version-check -q)
"${PIP[@]}" install --upgrade pip
"${PIP[@]}" install "torch==2.13.0"
"${PIP[@]}" install -e ".[train,test]"
# imagecorruptions declares the GUI build opencv-python, which clashes with the headless cv2
# simgen depends on; its real needs (numpy, Pillow, scipy, scikit-image, cv2) are ours.
"${PIP[@]}" install --no-deps "imagecorruptions==1.1.2"
echo "simgen installed in .venv (activate with: . .venv/bin/activate)"

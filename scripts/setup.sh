#!/usr/bin/env bash
# Install simgen with the trainer, the test tools, the viewer (rerun-sdk) and the Hugging Face
# export (datasets) into ./.venv (created if missing).
# torch is pinned first to the CPU build 2.13.0: a bare `torch` requirement with no torch
# installed would pull a multi-GB CUDA build. The project then asks for torch>=2.11,<3,
# which 2.13.0 satisfies, so nothing more is fetched.
set -euo pipefail
cd "$(dirname "$0")/.."
# The Filament renderer (the default) runs on Vulkan; without a GPU, on Mesa's lavapipe. The
# look is pinned to lavapipe of Mesa 25.0 (tests/test_look_pinned.py): Debian 12's own Mesa
# 22.3 keeps ~7.5 MB a rendered frame until the process exits (simgen/render/filament.py), so
# on Debian 12 lavapipe comes from bookworm-backports.
VULKAN_PACKAGES="mesa-vulkan-drivers libvulkan1"
PINNED_MESA="25.0"
codename=$( (. /etc/os-release 2>/dev/null && echo "${VERSION_CODENAME:-}") || true)
mesa=$(dpkg-query -W -f '${Version}' mesa-vulkan-drivers 2>/dev/null || true)
if ! ldconfig -p 2>/dev/null | grep -q libvulkan.so.1 || [ ! -d /usr/share/vulkan/icd.d ] \
    || { [ "$codename" = bookworm ] && [ "${mesa#"$PINNED_MESA".}" = "$mesa" ]; }; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    export DEBIAN_FRONTEND=noninteractive
    if [ "$codename" = bookworm ]; then
      echo "installing lavapipe of Mesa $PINNED_MESA for the Filament renderer (bookworm-backports)"
      echo "deb http://deb.debian.org/debian bookworm-backports main" \
        > /etc/apt/sources.list.d/simgen-bookworm-backports.list
      apt-get update -qq
      apt-get install -y -qq --no-install-recommends libvulkan1 >/dev/null
      if ! apt-get install -y -qq --no-install-recommends -t bookworm-backports \
          mesa-vulkan-drivers >/dev/null; then
        echo "NOTE: bookworm-backports' Mesa did not install; Debian 12's own is used instead" \
          "(Filament keeps ~7.5 MB a frame there; tests/test_look_pinned.py will say so)" >&2
        apt-get install -y -qq --no-install-recommends mesa-vulkan-drivers >/dev/null
      fi
    else
      echo "installing Vulkan for the Filament renderer: apt-get install $VULKAN_PACKAGES"
      apt-get update -qq
      apt-get install -y -qq --no-install-recommends $VULKAN_PACKAGES >/dev/null
    fi
  else
    echo "NOTE: the Filament look is pinned to lavapipe of Mesa $PINNED_MESA (found: ${mesa:-none});" >&2
    echo "      as root, scripts/setup.sh installs it (Debian 12: from bookworm-backports)." >&2
  fi
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
PIP=(.venv/bin/python -m pip --disable-pip-version-check -q)
"${PIP[@]}" install --upgrade pip
"${PIP[@]}" install -c constraints.txt "torch==2.13.0"
# constraints.txt pins what the data depends on (mujoco above all), so a fresh install renders
# the look the tests and the committed figures were measured with.
"${PIP[@]}" install -c constraints.txt -e ".[train,test,view,hf,docs]"
# imagecorruptions declares the GUI build opencv-python, which clashes with the headless cv2
# simgen depends on; its real needs (numpy, Pillow, scipy, scikit-image, cv2) are ours.
"${PIP[@]}" install -c constraints.txt --no-deps "imagecorruptions==1.1.2"
if problem=$(.venv/bin/python -c "from simgen.render.backend import filament_problem as p; \
import sys; r = p(); print(r or ''); sys.exit(1 if r else 0)"); then
  echo "renderer: filament (Vulkan) works"
else
  echo "NOTE: the Filament renderer cannot start here ($problem)." >&2
  echo "      Install Vulkan (Debian/Ubuntu: sudo apt-get install $VULKAN_PACKAGES);" >&2
  echo "      until then simgen renders with --renderer classic (MuJoCo's OpenGL look)." >&2
fi
echo "simgen installed in .venv (activate with: . .venv/bin/activate)"

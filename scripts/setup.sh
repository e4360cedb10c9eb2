#!/usr/bin/env bash
# Set up a fresh machine for simvo: system packages, a venv at .venv, and the package itself.
#
#   bash scripts/setup.sh          # idempotent; reuses .venv when it exists
#
# Off-screen rendering uses EGL on Mesa (software llvmpipe where there is no GPU); ffmpeg is
# used by the streaming tests. A CPU build of torch is preferred where one is available
# locally (pip's find-links or an already installed torch); otherwise pip takes torch from
# PyPI within the range pyproject.toml allows.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(libegl1 libgl1 libgles2 libegl-mesa0 libgl1-mesa-dri libglx-mesa0 ffmpeg)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing system packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($PYTHON --version)"
  $PYTHON -m venv .venv
fi
PIP=(.venv/bin/python -m pip --disable-pip-version-check -q)

# Prefer a local CPU wheel of torch 2.13.0 (as users pre-install one); pip's find-links
# resolve it offline. Fall back to whatever the pyproject range admits.
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  # --no-index: succeeds only where the wheel lies on local disk; its own dependencies come
  # with the project install below.
  if "${PIP[@]}" install --no-index --no-deps "torch==2.13.0" >/dev/null 2>&1; then
    echo "setup: installed the local CPU build of torch 2.13.0"
  fi
fi
echo "setup: installing simvo and its dependencies"
"${PIP[@]}" install -e ".[dev,bench]"
# Optional: torchao for `--precision int8-static` (PT2E static int8). Set-up goes on without it;
# its tests then skip and say why.
if "${PIP[@]}" install -e ".[int8]"; then
  echo "setup: installed the int8 extra (torchao $(.venv/bin/python -c 'import importlib.metadata as m; print(m.version("torchao"))' 2>/dev/null || echo '?'))"
else
  echo "setup: warning: the int8 extra (torchao) did not install: --precision int8-static and its tests are unavailable"
fi
echo "setup: done ($(.venv/bin/python -c 'import torch, mujoco; print("torch", torch.__version__, "mujoco", mujoco.__version__)'))"

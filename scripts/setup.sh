#!/usr/bin/env bash
# Set up ctcs on a fresh Debian 12 / Ubuntu machine: system packages, a virtual environment
# in .venv, and the project (editable, with its test extras). Idempotent.
#   ./scripts/setup.sh            # everything
#   CTCS_SKIP_APT=1 ./scripts/setup.sh   # when the system packages are already there
set -euo pipefail
cd "$(dirname "$0")/.."

# libegl1 + libgl1-mesa-dri: offscreen rendering for `ctcs sim --video` (MuJoCo over EGL).
APT_PACKAGES=(build-essential pkg-config libeigen3-dev coinor-libipopt-dev liburdfdom-dev
              libblas-dev liblapack-dev python3-venv python3-dev libegl1 libgl1-mesa-dri)

if [[ "${CTCS_SKIP_APT:-0}" != 1 ]]; then
  SUDO=""
  [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  echo "ctcs setup: installing system packages (${APT_PACKAGES[*]})" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${APT_PACKAGES[@]}" >/dev/null
fi

PY=${PYTHON:-python3}
if [[ ! -x .venv/bin/python ]]; then
  echo "ctcs setup: creating .venv with $($PY --version)" >&2
  $PY -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
echo "ctcs setup: building and installing ctcs (C++ core: Pinocchio, Eigen, Ipopt)" >&2
.venv/bin/python -m pip install -q -e ".[test]"
.venv/bin/python -c "import ctcs, ctcs._core; print('ctcs setup: ok, ctcs', ctcs.__version__)" >&2

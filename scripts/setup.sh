#!/usr/bin/env bash
# Create .venv (if missing) and install the project with the exact versions of requirements.lock.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -r requirements.lock
.venv/bin/python -m pip install --quiet --no-deps -e .
# The controller's compiled kernels (numba): compiled here once, into numba's on-disk cache, so that no run
# pays it (about 40 s on 2 cores; a later process loads them in ~0.4 s).
echo "compiling the controller's kernels (once)..."
.venv/bin/python -c "from controller.controller import AdmittanceController as A; from controller.config import ControllerConfig as C; from controller.kinematics import Kinematics as K; A(C(), K())"

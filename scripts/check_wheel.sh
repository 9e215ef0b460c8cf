#!/usr/bin/env bash
# Check a normal (non-editable) install: build the wheel from a clean copy of the work tree, install it
# with the exact versions of requirements.lock into a fresh venv, and use it from a folder outside the
# repository, where only the installed package can provide the code and the robot model.
# Exits non-zero on the first failure. Everything happens in one temporary folder, removed at the end.
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-python3}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/vaf-check-wheel.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
unset PYTHONPATH PYTHONHOME  # nothing may reach the source tree behind the installed package's back
SECONDS=0
step() { printf 'check_wheel [%3ds]: %s\n' "$SECONDS" "$*"; }

step "copying the sources (without build/, *.egg-info: stale build output would end up in the wheel)"
mkdir "$WORK/src"
tar -C "$REPO" --exclude=./.git --exclude=./.venv --exclude=./build --exclude=./dist --exclude=./results \
  --exclude='*.egg-info' --exclude=__pycache__ --exclude=.pytest_cache --exclude=.hypothesis --exclude='*.rrd' \
  -cf - . | tar -C "$WORK/src" -xf -

step "creating a fresh venv and installing requirements.lock"
"$PY" -m venv "$WORK/venv"
VPY="$WORK/venv/bin/python"
"$VPY" -m pip install --quiet --upgrade pip
"$VPY" -m pip install --quiet -r "$REPO/requirements.lock"

step "building the wheel"
"$VPY" -m pip wheel --quiet --no-deps -w "$WORK/dist" "$WORK/src"
WHEELS=("$WORK"/dist/vaf_testbed-*.whl)
[ "${#WHEELS[@]}" -eq 1 ] && [ -f "${WHEELS[0]}" ] || { echo "check_wheel: expected one vaf_testbed wheel, got: ${WHEELS[*]}" >&2; exit 1; }
WHEEL=${WHEELS[0]}
"$VPY" - "$WHEEL" <<'EOF'
import sys, zipfile
names = set(zipfile.ZipFile(sys.argv[1]).namelist())
missing = [n for n in ("models/__init__.py", "models/irb140/irb140.xml", "models/irb140/scene.xml") if n not in names]
if missing:
    sys.exit(f"check_wheel: {sys.argv[1]} lacks {', '.join(missing)}")
EOF

step "installing $(basename "$WHEEL") (non-editable, --no-deps)"
"$VPY" -m pip install --quiet --no-deps "$WHEEL"

RUN="$WORK/run"
mkdir "$RUN"
cd "$RUN"
step "using the installed package from $RUN"
"$VPY" - "$WORK/venv" <<'EOF'
import sys
from pathlib import Path
import models, sim
venv = Path(sys.argv[1]).resolve()
for what, path in (("models", Path(models.__file__)), ("sim", Path(sim.__file__)), ("scene", models.scene_path())):
    if venv not in path.resolve().parents:
        sys.exit(f"check_wheel: {what} comes from {path}, not from the venv {venv}")
EOF
"$VPY" -c "import gymnasium, sim; env = gymnasium.make('vaf/ManualGuidance-v0'); env.reset(seed=0); env.step(env.action_space.sample()); print('gym ok')"
"$WORK/venv/bin/vaf" record --technique VAF --every-k 1000 --out "$RUN/trial.rrd"
[ -s "$RUN/trial.rrd" ] || { echo "check_wheel: vaf record wrote no $RUN/trial.rrd" >&2; exit 1; }
step "EGM on localhost from the installed package (the extra [robot] is in requirements.lock)"
"$WORK/venv/bin/vaf" egm-demo --seconds 2 --technique IAF-L > "$RUN/egm.json"
"$VPY" -c "import json, sys; r = json.load(open(sys.argv[1])); sys.exit(0 if r['packets']['lost'] == 0 else 'check_wheel: egm-demo lost packets')" "$RUN/egm.json"
VERSION=$("$WORK/venv/bin/vaf" --version)
echo "$VERSION"
EXPECTED="vaf $("$VPY" -c 'import sys, tomllib; print(tomllib.load(open(sys.argv[1], "rb"))["project"]["version"])' "$REPO/pyproject.toml")"
[ "$VERSION" = "$EXPECTED" ] || { echo "check_wheel: vaf --version printed '$VERSION', expected '$EXPECTED'" >&2; exit 1; }
step "ok"

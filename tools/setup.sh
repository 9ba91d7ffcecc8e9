#!/usr/bin/env bash
# Installs what dexnet's tests and demos use besides Rust: the Python readers the tests open
# exported files with (tools/requirements-test.txt: numpy, pandas, h5py, python-fcl) in .venv, and ONNX
# Runtime's shared library (the embedding CNN; dexnet loads it at run time) in .ort. Idempotent;
# run from anywhere. Says what it installs; a second run installs nothing.
set -euo pipefail
cd "$(dirname "$0")/.."
say() { printf 'setup: %s\n' "$*" >&2; }
PY=${PYTHON:-python3}
command -v "$PY" >/dev/null || { say "$PY is missing; on Debian or Ubuntu: sudo apt-get install python3 python3-venv python3-pip"; exit 1; }
if [ ! -x .venv/bin/python ]; then
    say "creating .venv with $("$PY" --version 2>&1)"
    "$PY" -m venv .venv || { say "python3 cannot make a venv; on Debian or Ubuntu: sudo apt-get install python3-venv"; exit 1; }
fi
if ! .venv/bin/python -c 'import numpy, pandas, h5py, fcl' 2>/dev/null; then
    say "installing into .venv: $(grep -v '^#' tools/requirements-test.txt | tr '\n' ' ')(about 60 MB)"
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -r tools/requirements-test.txt
if [ ! -e .ort/onnxruntime/capi ]; then
    say "installing ONNX Runtime 1.31.1 into .ort (about 17 MB)"
    .venv/bin/python -m pip install -q --disable-pip-version-check --target .ort onnxruntime==1.31.1
fi
say "ready: .venv (test readers) and .ort (ONNX Runtime); now: cargo test --locked"

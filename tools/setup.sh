#!/usr/bin/env bash
# Installs what dexnet's tests and demos use besides Rust: Python readers (numpy, pandas, h5py) in
# .venv. Idempotent; run from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
command -v "$PY" >/dev/null || { echo "setup: $PY is missing (install python3)" >&2; exit 1; }
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -r tools/requirements-test.txt
# ONNX Runtime's shared library for the embedding CNN (dexnet loads it at run time).
[ -e .ort/onnxruntime/capi ] || .venv/bin/python -m pip install -q --disable-pip-version-check --target .ort onnxruntime==1.31.1

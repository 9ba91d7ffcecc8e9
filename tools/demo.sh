#!/usr/bin/env bash
# The main job on the embedded default: build dexnet, make a database from the meshes in
# fixtures/, compute every stage (SDF, grasps, P_F, features, embeddings, index), list it, show
# the mug's best grasps and its most similar objects, plan grasps on it with the correlated
# bandit, and draw the result into demo-mug.png.
# Run from anywhere; writes ./demo.redb in the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "demo: cargo is missing; install Rust from rustup.rs first" >&2; exit 1; }
# ONNX Runtime for the embedding stage, from its PyPI wheel, once (dexnet loads it at run time).
if [ -z "${ORT_DYLIB_PATH:-}" ] && [ ! -e .ort/onnxruntime/capi ]; then
    command -v python3 >/dev/null || { echo "demo: python3 is missing; it installs ONNX Runtime (pip install --target .ort onnxruntime==1.31.1)" >&2; exit 1; }
    python3 -m pip install -q --disable-pip-version-check --target .ort onnxruntime==1.31.1
fi
cargo build --release --locked --quiet
bin=./target/release/dexnet
db=${DEXNET_DB:-demo.redb}
rm -f "$db"
"$bin" --db "$db" init
"$bin" --db "$db" import fixtures/meshes
"$bin" --db "$db" build
"$bin" --db "$db" ls
"$bin" --db "$db" show meshes/mug_r04_h10
"$bin" --db "$db" similar meshes/mug_r04_h10 -k 5
"$bin" --db "$db" plan meshes/mug_r04_h10 --policy dexnet --iterations 2000 --neighbors 5
"$bin" --db "$db" render meshes/mug_r04_h10 --out demo-mug.png --force

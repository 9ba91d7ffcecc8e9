#!/usr/bin/env bash
# The main job on the embedded default: build dexnet, make a database from the meshes in
# fixtures/, compute every stage (SDF, grasps, P_F, features, embeddings, index), list it, show
# the mug's best grasps and its most similar objects, plan grasps on it with the correlated
# bandit, and draw the result into demo-mug.png.
# Run from anywhere; writes ./demo.redb in the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
say() { printf 'demo: %s\n' "$*" >&2; }
command -v cargo >/dev/null || { say "cargo is missing; install Rust from https://rustup.rs first"; exit 1; }
# ONNX Runtime for the embedding stage, from its PyPI wheel, once (dexnet loads it at run time).
if [ -z "${ORT_DYLIB_PATH:-}" ] && [ ! -e .ort/onnxruntime/capi ]; then
    if ! command -v python3 >/dev/null || ! python3 -m pip --version >/dev/null 2>&1; then
        say "python3 with pip is missing; it installs ONNX Runtime (about 17 MB) into .ort/."
        say "On Debian or Ubuntu: sudo apt-get install python3 python3-pip python3-venv"
        exit 1
    fi
    say "installing ONNX Runtime 1.31.1 from PyPI into .ort/ (about 17 MB, once)"
    python3 -m pip install -q --disable-pip-version-check --target .ort onnxruntime==1.31.1
fi
if [ ! -x target/debug/dexnet ]; then
    say "first build: cargo compiles about 150 crates, about 7 minutes on 2 cores;"
    say "the tests (bash tools/setup.sh && cargo test --locked) reuse this build afterwards"
fi
# The dev profile (Cargo.toml: optimised dependencies, dexnet at opt-level 1) is the one the
# tests use, so `cargo test` does not compile everything again.
cargo build --locked
bin=./target/debug/dexnet
db=${DEXNET_DB:-demo.redb}
rm -f "$db"
say "building $db from fixtures/meshes (13 objects, every stage: under a minute)"
"$bin" --db "$db" init
"$bin" --db "$db" import fixtures/meshes
"$bin" --db "$db" build
"$bin" --db "$db" ls
"$bin" --db "$db" show meshes/mug_r04_h10
"$bin" --db "$db" similar meshes/mug_r04_h10 -k 5
"$bin" --db "$db" plan meshes/mug_r04_h10 --policy dexnet --iterations 2000 --neighbors 5
"$bin" --db "$db" render meshes/mug_r04_h10 --out demo-mug.png --force
say "done: demo-mug.png shows the mug's 10 best grasps; ./target/debug/dexnet --help for more"

#!/usr/bin/env bash
# The main job on the embedded default: build dexnet, make a database from the meshes in
# fixtures/, compute every stage (SDF, grasps, P_F), list it and show the best grasps of the mug.
# Run from anywhere; writes ./demo.redb in the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "demo: cargo is missing; install Rust from rustup.rs first" >&2; exit 1; }
cargo build --release --locked --quiet
bin=./target/release/dexnet
db=${DEXNET_DB:-demo.redb}
rm -f "$db"
"$bin" --db "$db" init
"$bin" --db "$db" import fixtures/meshes
"$bin" --db "$db" build
"$bin" --db "$db" ls
"$bin" --db "$db" show meshes/mug_r04_h10

#!/usr/bin/env bash
# The main job on the embedded default: build dexnet, make a database from the meshes in
# fixtures/, and list it. Run from anywhere; writes ./demo.redb in the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "demo: cargo is missing; install Rust from rustup.rs first" >&2; exit 1; }
cargo build --release --locked --quiet
bin=./target/release/dexnet
db=${DEXNET_DB:-demo.redb}
rm -f "$db"
"$bin" --db "$db" init
"$bin" --db "$db" import fixtures/meshes
"$bin" --db "$db" ls
first=$("$bin" --db "$db" ls --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["objects"][0]["key"])' 2>/dev/null || true)
if [ -n "$first" ]; then "$bin" --db "$db" show "$first"; fi

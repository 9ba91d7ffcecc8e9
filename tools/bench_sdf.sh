#!/usr/bin/env bash
# SDF benchmark against the pysdf peer (benches/sdf.rs): installs the peer tools on first use,
# makes the test meshes, then prints dexnet vs pysdf seconds and ratios, accuracy against brute
# force and query rates. Extra arguments go to the bench; see its header for the environment.
set -euo pipefail
cd "$(dirname "$0")/.."
PEERS=${DEXNET_PEERS:-$HOME/peers}
SHARED=${DEXNET_SHARED:-$(pwd)/../shared}
if [ ! -x "$PEERS/.venv/bin/python" ]; then
  mkdir -p "$PEERS" && cp -r "$SHARED/peers/." "$PEERS/" && "$PEERS/setup.sh"
fi
[ -f "$PEERS/data/sphere_20k.obj" ] || "$PEERS/.venv/bin/python" "$PEERS/make_meshes.py"
DEXNET_PEERS=$PEERS DEXNET_SHARED=$SHARED cargo bench --bench sdf -- "$@"

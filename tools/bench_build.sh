#!/usr/bin/env bash
# Benchmark: `dexnet build` of every mesh in ../shared/meshes on this machine's cores, reporting
# objects per hour for each stage and peak memory (GNU time's maximum resident set size).
#   bash tools/bench_build.sh [MESH_DIR] [JOBS]
set -euo pipefail
cd "$(dirname "$0")/.."
meshes=${1:-../shared/meshes}
jobs=${2:-$(nproc)}
cargo build --release --locked --quiet
bin=$PWD/target/release/dexnet
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
db=$tmp/bench.redb
"$bin" --db "$db" init >/dev/null
"$bin" --db "$db" import "$meshes" --json >/dev/null || true
n=$("$bin" --db "$db" ls --json | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["objects"]))')
for stage in sdf grasps quality; do
  /usr/bin/time -f "%e %M" -o "$tmp/time" "$bin" --db "$db" build --jobs "$jobs" --stages "$stage" --json > "$tmp/out.json"
  read -r secs rss < "$tmp/time"
  python3 - "$stage" "$n" "$secs" "$rss" "$tmp/out.json" <<'PY'
import json, sys
stage, n, secs, rss, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
doc = json.load(open(out))
failed = len(doc["failed"])
print(f"{stage:8s} {n} objects in {secs:7.1f} s -> {n / secs * 3600:9.0f} objects/hour, peak RSS {rss / 1024:6.0f} MiB, {failed} failed")
PY
done
du -h "$db" | awk '{print "database size " $1}'

#!/usr/bin/env bash
# The limits of issue 8, measured with the release binary:
#  1. a mesh of FACES faces (default 10 million; a torus from tools/make_big_mesh.py, binary PLY)
#     is imported and built: wall time and peak RSS of `dexnet import` and `dexnet build`;
#  2. a synthetic database of OBJECTS objects (default 10,000; tools/make_big_db.sh): median open
#     time in-process (tools/open_time.rs: `Store::open` plus a read) and median wall time of
#     `dexnet ls` and `dexnet ls --json` (whole process) over RUNS runs. Targets: open < 100 ms,
#     ls < 1 s.
#
#   tools/bench_limits.sh                 everything, files under $LIMITS_DIR (/tmp/dexnet-limits)
#   FACES=1000000 OBJECTS=1000 tools/bench_limits.sh     smaller, for a quick look
#   BUILD_ARGS="--sdf-dim 64" tools/bench_limits.sh      other build flags (default: defaults)
#   SKIP_MESH=1 / SKIP_DB=1                              only one half
#
# Generated files stay in $LIMITS_DIR (reused on the next run; delete it to regenerate) and are
# never meant for the repository.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${LIMITS_DIR:-/tmp/dexnet-limits}
FACES=${FACES:-10000000}
OBJECTS=${OBJECTS:-10000}
RUNS=${RUNS:-7}
BUILD_ARGS=${BUILD_ARGS:-}
mkdir -p "$WORK"
cargo build --release --locked --quiet --bin dexnet --example open_time
D=target/release/dexnet

# `/usr/bin/time -v` output -> "12.3 s, peak RSS 456 MiB".
summary() {
    python3 - "$1" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1))
wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", t).group(1)
secs = sum(float(x) * 60 ** i for i, x in enumerate(reversed(wall.split(":"))))
print(f"{secs:.1f} s wall, peak RSS {rss / 1024:.0f} MiB")
PY
}

# Median wall time of a command over RUNS runs, in ms.
median_ms() {
    python3 - "$RUNS" "$@" <<'PY'
import subprocess, sys, time
runs, cmd = int(sys.argv[1]), sys.argv[2:]
ts = []
for _ in range(runs):
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    ts.append((time.perf_counter() - t) * 1e3)
s = sorted(ts)
print(f"median {s[len(s) // 2]:.0f} ms over {runs} runs (min {s[0]:.0f}, max {s[-1]:.0f})")
PY
}

if [[ -z ${SKIP_MESH:-} ]]; then
    mesh=$WORK/torus_$FACES.ply
    [[ -f $mesh ]] || python3 tools/make_big_mesh.py "$mesh" --faces "$FACES"
    db=$WORK/big.redb
    rm -f "$db"
    "$D" --db "$db" init >/dev/null
    /usr/bin/time -v "$D" --db "$db" import "$mesh" >/dev/null 2>"$WORK/import.time"
    echo "import of $(basename "$mesh") ($(du -h "$mesh" | cut -f1)): $(summary "$WORK/import.time")"
    # shellcheck disable=SC2086
    /usr/bin/time -v "$D" --db "$db" build $BUILD_ARGS >"$WORK/build.out" 2>"$WORK/build.time"
    echo "build ${BUILD_ARGS:-(default flags)}: $(summary "$WORK/build.time")"
    sed 's/^/    /' "$WORK/build.out"
    "$D" --db "$db" check | sed 's/^/    check: /'
fi

if [[ -z ${SKIP_DB:-} ]]; then
    many=$WORK/objects_$OBJECTS.redb
    [[ -f $many ]] || tools/make_big_db.sh "$many" "$OBJECTS" "$D"
    echo "database of $OBJECTS objects: $(du -h "$many" | cut -f1)"
    target/release/examples/open_time "$many" "$RUNS" 2>/dev/null
    echo "dexnet ls: $(median_ms "$D" --db "$many" ls)"
    echo "dexnet ls --json: $(median_ms "$D" --db "$many" ls --json)"
    echo "dexnet show (open + one object): $(median_ms "$D" --db "$many" show synth/000000)"
fi

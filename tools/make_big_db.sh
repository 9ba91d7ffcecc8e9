#!/usr/bin/env bash
# Writes a synthetic database of N small objects for the limits benchmark (issue 8):
# N generated OBJ meshes (UV spheres, each with its own size, squash and tessellation, so every
# object has its own content and statistics) imported with `dexnet import` in one run.
#
#   tools/make_big_db.sh DB [N=10000] [DEXNET=target/release/dexnet]
#
# The meshes are written to a temporary folder and removed afterwards; DB must not exist.
set -euo pipefail
DB=${1:?usage: tools/make_big_db.sh DB [N] [DEXNET]}
N=${2:-10000}
DEXNET=${3:-$(dirname "$0")/../target/release/dexnet}
[[ -e $DB ]] && { echo "$DB exists; remove it first" >&2; exit 1; }
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
python3 - "$TMP/synth" "$N" <<'PY'
import math, os, random, sys
out, n = sys.argv[1], int(sys.argv[2])
rng = random.Random(8)
for k in range(n):
    # Keys are `synth/NNNNNN`.
    rings, segs = rng.randint(5, 12), rng.randint(6, 16)
    r, sz = rng.uniform(0.01, 0.08), rng.uniform(0.4, 1.0)
    lines = ["v 0 0 %.6f" % (r * sz)]
    for i in range(1, rings):
        th = math.pi * i / rings
        for j in range(segs):
            ph = 2 * math.pi * j / segs
            lines.append("v %.6f %.6f %.6f" % (r * math.sin(th) * math.cos(ph), r * math.sin(th) * math.sin(ph), r * sz * math.cos(th)))
    lines.append("v 0 0 %.6f" % (-r * sz))
    last = len(lines)
    ring = lambda i, j: 2 + (i * segs) + (j % segs)
    for j in range(segs):
        lines.append("f 1 %d %d" % (ring(0, j), ring(0, j + 1)))
    for i in range(rings - 2):
        for j in range(segs):
            lines.append("f %d %d %d %d" % (ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)))
    for j in range(segs):
        lines.append("f %d %d %d" % (ring(rings - 2, j), last, ring(rings - 2, j + 1)))
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "%06d.obj" % k), "w") as fh:
        fh.write("\n".join(lines) + "\n")
PY
"$DEXNET" --db "$DB" init >/dev/null
"$DEXNET" --db "$DB" import "$TMP/synth" | tail -n 1
echo "$DB: $(du -h "$DB" | cut -f1), $("$DEXNET" --db "$DB" ls --json | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["objects"]))') objects"

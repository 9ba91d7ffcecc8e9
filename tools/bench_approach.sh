#!/usr/bin/env bash
# The approach stage's cost against the quality stage's, per object, and the fraction of grasps
# with a collision-free approach per gripper (panda, robotiq-2f85, yumi) per dataset, on a small
# deterministic subset of the shared meshes: the first N mesh files (sorted by path) of each
# dataset folder. Default build settings (250 grasps, 500 samples, a 100^3 grid); the YCB, KIT and
# adversarial meshes are metric scans (imported --scanned), the others are rescaled as usual.
#
#   tools/bench_approach.sh [N=3] [MESHES=../shared/meshes]
#
# Uses $DEXNET, else $CARGO_TARGET_DIR/debug/dexnet, else target/debug/dexnet (the dev profile
# is optimised). Each stage runs as its own `dexnet build --objects KEY --stages S` and its time
# is the build's own "seconds" (the stage alone, the file opened and closed). Prints one line per
# object and gripper, then the summary: per dataset and gripper the fraction of grasps with a free
# approach, and the approach/quality time ratio (median and worst over objects), with the search
# alone beside it (the stage again with --samples 1: one hand-aware P_F sample per grasp).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-3}
MESHES=${2:-../shared/meshes}
DEXNET=${DEXNET:-${CARGO_TARGET_DIR:-target}/debug/dexnet}
GRIPPERS=(panda robotiq-2f85 yumi)
[ -x "$DEXNET" ] || { echo "no dexnet binary at $DEXNET: cargo build first (or set DEXNET)" >&2; exit 1; }
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
DB=$WORK/bench.redb
MANIFEST=$WORK/manifest.tsv

printf 'file\tkey\tdataset\tscanned\n' >"$MANIFEST"
for d in $(find "$MESHES" -mindepth 1 -maxdepth 1 -type d | LC_ALL=C sort); do
    ds=$(basename "$d")
    case $ds in ycb | kit | adversarial) scanned=yes ;; *) scanned=no ;; esac
    find "$d" -type f \( -iname '*.obj' -o -iname '*.off' -o -iname '*.stl' -o -iname '*.ply' \) |
        LC_ALL=C sort | awk -v n="$N" "NR <= n" | while read -r f; do
        rel=${f#"$d"/}
        printf '%s\t%s\t%s\t%s\n' "$(realpath "$f")" "$ds/${rel%.*}" "$ds" "$scanned"
    done >>"$MANIFEST"
done

"$DEXNET" --db "$DB" init >/dev/null
"$DEXNET" --db "$DB" import --layout manifest --manifest "$MANIFEST" >/dev/null
"$DEXNET" --db "$DB" build --stages sdf,grasps >/dev/null
KEYS=$("$DEXNET" --db "$DB" ls --json | python3 -c 'import json,sys; print("\n".join(o["key"] for o in json.load(sys.stdin)["objects"]))')

seconds() { python3 -c 'import json,sys; print(json.load(sys.stdin)["seconds"])'; }
RESULTS=$WORK/results.tsv
: >"$RESULTS"
for key in $KEYS; do
    q=$("$DEXNET" --db "$DB" build --objects "$key" --stages quality --json | seconds)
    for g in "${GRIPPERS[@]}"; do
        a=$("$DEXNET" --db "$DB" build --objects "$key" --stages approaches --gripper "$g" --json | seconds)
        counts=$("$DEXNET" --db "$DB" show "$key" --json --top 100000 | python3 -c '
import json, sys
d = json.load(sys.stdin)
g = d["grasps"]
print(len(g), sum(1 for x in g if (x.get("free_approaches") or 0) > 0), sum(1 for x in g if x.get("fits")))')
        read -r n free fits <<<"$counts"
        # The search alone: the same stage with one hand-aware P_F sample per grasp.
        s=$("$DEXNET" --db "$DB" build --objects "$key" --stages approaches --gripper "$g" --samples 1 --json | seconds)
        printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$key" "$g" "$q" "$a" "$n" "$free" "$fits" "$s" | tee -a "$RESULTS"
    done
done

python3 - "$RESULTS" <<'EOF'
import collections, statistics, sys
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
by = collections.defaultdict(list)
for key, g, q, a, n, free, fits, search in rows:
    by[(key.split("/")[0], g)].append((key, float(q), float(a), int(n), int(free), int(fits), float(search)))
print()
print(f"{'dataset':<12} {'gripper':<13} {'objects':>7} {'grasps':>6} {'fit':>6} {'free':>6} "
      f"{'quality s':>9} {'approach s':>10} {'ratio med':>9} {'ratio max':>9} {'search med':>10}")
total = collections.defaultdict(lambda: [0, 0, 0, 0.0, 0.0, [], []])
med = lambda r: statistics.median(r) if r else float("nan")
top = lambda r: max(r) if r else float("nan")
for (ds, g), v in sorted(by.items()):
    n = sum(x[3] for x in v); free = sum(x[4] for x in v); fits = sum(x[5] for x in v)
    q = sum(x[1] for x in v); a = sum(x[2] for x in v)
    # Objects without grasps time only the file's opening: left out of the ratios.
    ratios = [x[2] / x[1] for x in v if x[1] > 0 and x[3] > 0]
    search = [x[6] / x[1] for x in v if x[1] > 0 and x[3] > 0]
    t = total[g]; t[0] += n; t[1] += free; t[2] += fits; t[3] += q; t[4] += a; t[5] += ratios; t[6] += search
    print(f"{ds:<12} {g:<13} {len(v):>7} {n:>6} {fits / max(n, 1):>6.1%} {free / max(n, 1):>6.1%} "
          f"{q:>9.2f} {a:>10.2f} {med(ratios):>9.2f} {top(ratios):>9.2f} {med(search):>10.2f}")
for g, (n, free, fits, q, a, ratios, search) in sorted(total.items()):
    print(f"{'all':<12} {g:<13} {'':>7} {n:>6} {fits / max(n, 1):>6.1%} {free / max(n, 1):>6.1%} "
          f"{q:>9.2f} {a:>10.2f} {med(ratios):>9.2f} {top(ratios):>9.2f} {med(search):>10.2f}")
print("\nfit: grasps within the opening; free: grasps with a collision-free approach; ratio: the")
print("approach stage's seconds over the quality stage's for the same object (the issue asks for")
print("at most 0.20); search: the same with --samples 1, i.e. the approach search without the")
print("hand-aware P_F (objects without grasps left out)")
EOF

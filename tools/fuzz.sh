#!/usr/bin/env bash
# Runs every cargo-fuzz target (fuzz/fuzz_targets) one after another for SECONDS each, one
# libFuzzer process at a time, and prints each target's exec count and outcome.
#
#   tools/fuzz.sh [SECONDS] [TARGET...]      default: 600 seconds, every target
#   tools/fuzz.sh --cmin [TARGET...]         fold the working corpus into the committed seeds
#
# Needs a nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`). Each target reads the
# committed seeds in fuzz/corpus/TARGET and grows its working corpus in fuzz/corpus.work/TARGET
# (git-ignored); crashes land in fuzz/artifacts/TARGET and logs in $FUZZ_LOG_DIR (default
# fuzz/artifacts/logs). `--cmin` keeps the named seeds of fuzz/make_seeds.py, adds the fewest
# working-corpus inputs that reach coverage edges they miss (hit counts ignored, inputs cut to
# 1-2 KB), and writes the set back to fuzz/corpus/TARGET for committing.
set -euo pipefail
cd "$(dirname "$0")/.."

TOOLCHAIN=${FUZZ_TOOLCHAIN:-nightly}
LOG_DIR=${FUZZ_LOG_DIR:-fuzz/artifacts/logs}
ALL=(parse_obj parse_off parse_ply parse_stl parse_wrl preprocess records database)

# Flags per target: the database target's raw mode needs room for a small redb file.
max_len() {
    case "$1" in
        database) echo 131072 ;;
        preprocess) echo 32768 ;;
        *) echo 16384 ;;
    esac
}

# Longest input --cmin adds: short inputs reach the same edges, and keep the corpus small.
cmin_len() {
    case "$1" in
        preprocess) echo 1024 ;;
        *) echo 2048 ;;
    esac
}

CMIN=0
if [[ ${1:-} == --cmin ]]; then
    CMIN=1
    shift
fi
SECONDS_EACH=600
if [[ ${1:-} =~ ^[0-9]+$ ]]; then
    SECONDS_EACH=$1
    shift
fi
TARGETS=("$@")
[[ ${#TARGETS[@]} -gt 0 ]] || TARGETS=("${ALL[@]}")

# The SDF builder and grasp code use rayon; one thread keeps a fuzzer to one core.
export RAYON_NUM_THREADS=1

cargo +"$TOOLCHAIN" fuzz build -O
BIN_DIR=$(ls -d fuzz/target/*/release | head -n1)
mkdir -p "$LOG_DIR"

for t in "${TARGETS[@]}"; do
    seeds=fuzz/corpus/$t
    work=fuzz/corpus.work/$t
    mkdir -p "$seeds" "$work" "fuzz/artifacts/$t"
    if [[ $CMIN == 1 ]]; then
        fresh=$(mktemp -d)
        # Named seeds stay whole; libFuzzer keeps what the output folder already holds.
        find "$seeds" -maxdepth 1 -type f -name '*[._]*' -exec cp {} "$fresh" \;
        "$BIN_DIR/$t" -merge=1 -use_counters=0 -max_len="$(cmin_len "$t")" -timeout=10 -rss_limit_mb=2048 \
            "$fresh" "$seeds" "$work" >"$LOG_DIR/$t.cmin.log" 2>&1
        rm -rf "$seeds"
        mv "$fresh" "$seeds"
        echo "$t: $(ls "$seeds" | wc -l) seeds, $(du -sb "$seeds" | cut -f1) bytes"
        continue
    fi
    log=$LOG_DIR/$t.log
    echo "== $t: ${SECONDS_EACH}s, log $log"
    set +e
    "$BIN_DIR/$t" "$work" "$seeds" \
        -max_total_time="$SECONDS_EACH" -max_len="$(max_len "$t")" -timeout=10 -rss_limit_mb=2048 \
        -artifact_prefix="fuzz/artifacts/$t/" -print_final_stats=1 >"$log" 2>&1
    rc=$?
    set -e
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || true)
    if [[ $rc == 0 ]]; then
        echo "$t: ok, ${execs:-?} execs in ${SECONDS_EACH}s"
    else
        echo "$t: FAILED (exit $rc), ${execs:-?} execs; see $log and fuzz/artifacts/$t/"
        grep -m1 -E 'panicked|ERROR: libFuzzer|SUMMARY' "$log" || true
    fi
done

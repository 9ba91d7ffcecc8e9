#!/usr/bin/env python3
"""Force-closure throughput: dexnet's Rust LP against scipy ConvexHull on the same wrench sets.

    python3 tools/bench_closure.py [--grasps 2000] [--min-time 1.0]

Builds realistic two-contact grasps (a nominal antipodal jaw grasp across a 6 cm object with
contact points, normals and friction perturbed per sample, as in the Monte Carlo loop of DESIGN
2.4; 20 wrenches each) with the formulas of tools/make_closure_fixture.py, writes them in the
fixture format to a temporary folder, runs `cargo bench --bench force_closure -- --sets ...`
(which also times fixtures/closure/wrench_sets.json and writes its answers), then times the
Dex-Net-style Python check (scipy.spatial.ConvexHull, origin inside iff every facet offset is
below -1e-12) on the same sets, and prints both rates, their ratio and how often the answers agree.
Agreement ignores sets whose origin lies between 1e-12 and 1e-6 from the hull boundary, where
the two tolerances may legitimately differ. Needs cargo, numpy and scipy.
"""

import argparse
import json
import math
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import make_closure_fixture as fx  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent


def realistic_grasps(n, seed=2016):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        axis = fx.unit(rng)
        p1 = axis * 0.03 + rng.normal(size=3) * 0.005
        p2 = -axis * 0.03 + rng.normal(size=3) * 0.005
        n1 = -axis + rng.normal(size=3) * 0.3
        n2 = axis + rng.normal(size=3) * 0.3
        mu = max(0.0, 0.5 + 0.1 * rng.normal())
        geometry = {"points": [p1.tolist(), p2.tolist()],
                    "normals": [(n1 / np.linalg.norm(n1)).tolist(), (n2 / np.linalg.norm(n2)).tolist()],
                    "mu": mu, "com": [0.0, 0.0, 0.0], "rho": 0.05, "gamma": 2.0 / 3.0 * mu * 0.005,
                    "soft": True, "cone_facets": 8}
        out.append(fx.grasp_wrenches(geometry))
    return out


def write_sets(sets, path):
    offset, entries = 0, []
    for w in sets:
        entries.append({"offset": offset, "count": len(w)})
        offset += len(w)
    path.with_suffix(".bin").write_bytes(b"".join(np.ascontiguousarray(w, dtype="<f8").tobytes() for w in sets))
    path.write_text(json.dumps({"version": 1, "binary": path.with_suffix(".bin").name, "sets": entries}))


def scipy_rate(sets, min_time):
    """Best-of-2 evaluations per second of the scipy check, and its answers."""
    best, answers = 0.0, None
    for _ in range(2):
        start, evals = time.perf_counter(), 0
        while True:
            answers = [fx.scipy_closure(w) for w in sets]
            evals += len(sets)
            if time.perf_counter() - start >= min_time:
                break
        best = max(best, evals / (time.perf_counter() - start))
    return best, answers


def labels(sets):
    """True / False where unambiguous (origin >= 1e-6 inside, or outside, on or below 1e-12), else None."""
    out = []
    for w in sets:
        s = fx.scipy_signed(w)
        if s is None or s <= fx.ON_BOUNDARY:
            out.append(False)
        elif s >= fx.BOUNDARY_SKIP:
            out.append(True)
        else:
            out.append(None)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grasps", type=int, default=2000)
    parser.add_argument("--min-time", type=float, default=1.0)
    args = parser.parse_args()

    _, fixture = fx.read(ROOT / "fixtures" / "closure" / "wrench_sets.json")
    collections = {"fixture": [w for _, w in fixture], "py_grasps": realistic_grasps(args.grasps)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        write_sets(collections["py_grasps"], tmp / "py_grasps.json")
        cmd = ["cargo", "bench", "--bench", "force_closure", "--", "--sets", str(tmp / "py_grasps.json"),
               "--answers", str(tmp / "answers.txt"), "--min-time", str(args.min_time)]
        print("$", " ".join(cmd), flush=True)
        run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if run.returncode != 0:
            sys.exit(run.stderr[-4000:])
        print(run.stdout, end="")
        rust = {}
        for line in run.stdout.splitlines():
            if line.startswith("RESULT force_closure "):
                _, _, name, _, _, rate = line.split()
                rust[name] = float(rate)
        answers = {}
        for line in (tmp / "answers.txt").read_text().splitlines():
            name, i, a = line.split()
            answers.setdefault(name, []).append(a == "1")

    print(f"\n{'collection':<11} {'sets':>5} {'rust evals/s':>13} {'scipy evals/s':>14} {'ratio':>8}  agreement")
    for name, sets in collections.items():
        rate, scipy_answers = scipy_rate(sets, args.min_time)
        truth = labels(sets)
        decided = [(t, r, s) for t, r, s in zip(truth, answers[name], scipy_answers) if t is not None]
        rust_ok = sum(t == r for t, r, _ in decided)
        scipy_ok = sum(t == s for t, _, s in decided)
        print(f"{name:<11} {len(sets):>5} {rust[name]:>13.0f} {rate:>14.0f} {rust[name] / rate:>7.0f}x  "
              f"rust {rust_ok}/{len(decided)}, scipy {scipy_ok}/{len(decided)} "
              f"({len(sets) - len(decided)} within 1e-12..1e-6 of the boundary skipped)")
    print("(one core each; rust is best of 3 runs, scipy best of 2, on the same machine in the same run)")


if __name__ == "__main__":
    main()

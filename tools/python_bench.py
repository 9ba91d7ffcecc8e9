"""Read throughput of the Python package against h5py (a benchmark, not a test).

Usage: .venv/bin/python tools/python_bench.py DB [--repeat 3] [--objects N] [--grids N]

--objects and --grids take the first N objects (key order) with grasps and with grids (default:
all); `training_grasps()` then still reads every object, and the per-object loop in one snapshot
is the figure to compare with h5py.

Writes the database's grasps and grids to an HDF5 file with h5py (one group per object, the
grasp columns and the grid as uncompressed datasets: h5py's defaults), then times, best of
--repeat, in the same run:
  - every grasp of every object into numpy: `db.training_grasps()` (one call) and a loop of
    `db.grasps(key)`, against h5py reading the same columns per object and concatenating;
  - every SDF grid into numpy: `db.sdf(key)` per grid against h5py's `f[key]["sdf"][()]`.
The page caches are warm for both (the files were just written or read).
"""

from __future__ import annotations

import argparse
import atexit
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

import dexnet

COLUMNS = ["center", "axis", "width", "contacts", "normals", "pf", "successes", "samples", "epsilon"]


def best(f, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("db")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--objects", type=int, default=None)
    ap.add_argument("--grids", type=int, default=None)
    a = ap.parse_args()
    db = dexnet.open(a.db)
    keys = [o["key"] for o in db.objects() if o["grasps"]][: a.objects]
    with_sdf = [o["key"] for o in db.objects() if "sdf" in o["stages"]][: a.grids]
    tmp = Path(tempfile.mkdtemp())
    # The HDF5 copy is as large as the data read (GBs for a big database): gone on any exit.
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    h5 = tmp / "same.h5"
    with h5py.File(h5, "w") as f:
        for k in keys:
            g = db.grasps(k)
            grp = f.create_group(k)
            for c in COLUMNS:
                grp.create_dataset(c, data=g[c])
        for k in with_sdf:
            f.require_group(k).create_dataset("sdf", data=db.sdf(k).values)
    n = len(db.training_grasps()["pf"])
    print(f"{len(keys)} objects with {n} grasps, {len(with_sdf)} grids ({h5.stat().st_size / 1e6:.1f} MB as HDF5)")

    t_all, _ = best(lambda: db.training_grasps(), a.repeat)
    db_objects = len(db.keys())

    def loop():
        with db.snapshot() as s:
            return [s.grasps(k) for k in keys]

    t_loop, _ = best(loop, a.repeat)

    def h5_grasps():
        with h5py.File(h5, "r") as f:
            cols = {c: [] for c in COLUMNS}
            for k in keys:
                g = f[k]
                for c in COLUMNS:
                    cols[c].append(g[c][()])
            return {c: np.concatenate(v) for c, v in cols.items()}

    t_h5, _ = best(h5_grasps, a.repeat)
    print(f"grasps  dexnet training_grasps (all {db_objects} objects) {t_all * 1e3:8.1f} ms   "
          f"per-object loop, one snapshot ({len(keys)} objects) {t_loop * 1e3:8.1f} ms   "
          f"h5py ({len(keys)} objects) {t_h5 * 1e3:8.1f} ms   ratio h5py/dexnet loop {t_h5 / t_loop:.1f}x")

    if with_sdf:
        with db.snapshot() as s:
            per = []
            for k in with_sdf:
                t = time.perf_counter()
                s.sdf(k)
                per.append(time.perf_counter() - t)
        per_db = []
        for k in with_sdf[: min(len(with_sdf), 200)]:
            t = time.perf_counter()
            db.sdf(k)
            per_db.append(time.perf_counter() - t)
        with h5py.File(h5, "r") as f:
            per_h5 = []
            for k in with_sdf:
                t = time.perf_counter()
                f[k]["sdf"][()]
                per_h5.append(time.perf_counter() - t)
        d = db.sdf(with_sdf[0]).values.shape[0]
        print(f"sdf {d}^3  median ms per grid: dexnet in a snapshot {statistics.median(per) * 1e3:.2f}, "
              f"dexnet opening per call {statistics.median(per_db) * 1e3:.2f}, h5py {statistics.median(per_h5) * 1e3:.2f}")


if __name__ == "__main__":
    main()

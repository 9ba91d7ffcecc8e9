#!/usr/bin/env python3
"""Peer side of `cargo bench --bench export`: writes the grasp table that dexnet exported, with
pandas (csv), numpy (npz) and h5py (HDF5), and prints one JSON document of the timings.

    bench_export.py DEXNET_NPZ OUT_DIR [RUNS]

The table is loaded from dexnet's own .npz (not timed), the DataFrame with dexnet's csv columns
is built from it (not timed); each timed write is the median of RUNS (default 3; fewer when
they pass 20 s in all):
pandas `DataFrame.to_csv(index=False)` (its default float format is repr, shortest round-trip,
as dexnet's), `numpy.savez` (uncompressed, as dexnet's), and h5py writing the same arrays as
contiguous datasets in one file. It also reads dexnet's csv back with pandas to count its rows,
and compares dexnet's .npz entries byte for byte with numpy's.
"""

import json
import os
import statistics
import sys
import time

import numpy as np


def median_time(runs, f, budget_s=20.0):
    """Median of `runs` timings, stopping early once `budget_s` is spent (pandas' csv writer
    takes about a minute for a million rows; one run of it says enough)."""
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
        if sum(times) > budget_s:
            break
    return statistics.median(times)


def main():
    import h5py
    import pandas as pd

    npz_path, out_dir = sys.argv[1], sys.argv[2]
    runs = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    with np.load(npz_path) as z:
        arrays = {k: z[k] for k in z.files}
    idx = arrays["object_index"]
    cols = {
        "key": arrays["keys"][idx],
        "category": arrays["categories"][idx],
        "grasp_id": arrays["grasp_id"],
    }
    for name, parts in [("center", "xyz"), ("axis", "xyz")]:
        for i, p in enumerate(parts):
            cols[f"{name}_{p}"] = arrays[name][:, i]
        if name == "axis":
            cols["width"] = arrays["width"]
    for name, src in [("contact", "contacts"), ("normal", "normals")]:
        for j in range(2):
            for i, p in enumerate("xyz"):
                cols[f"{name}{j + 1}_{p}"] = arrays[src][:, j, i]
    for name in ["pf", "successes", "samples", "epsilon"]:
        cols[name] = arrays[name]
    df = pd.DataFrame(cols)

    csv_path = os.path.join(out_dir, "pandas.csv")
    npz_out = os.path.join(out_dir, "numpy.npz")
    h5_path = os.path.join(out_dir, "h5py.h5")

    def write_h5():
        with h5py.File(h5_path, "w") as f:
            for k, v in arrays.items():
                if v.dtype.kind == "U":
                    v = np.char.encode(v, "utf-8")
                f.create_dataset(k, data=v)

    t_csv = median_time(runs, lambda: df.to_csv(csv_path, index=False))
    t_npz = median_time(runs, lambda: np.savez(npz_out, **arrays))
    t_h5 = median_time(runs, write_h5)

    dexnet_csv = os.path.join(os.path.dirname(npz_path), "dexnet.csv")
    csv_rows = len(pd.read_csv(dexnet_csv)) if os.path.exists(dexnet_csv) else None
    # dexnet encodes each array exactly as numpy.save does: the zip entries should be identical.
    import zipfile

    with zipfile.ZipFile(npz_path) as zd, zipfile.ZipFile(npz_out) as zn:
        npz_equal = sorted(zd.namelist()) == sorted(zn.namelist()) and all(
            zd.read(name) == zn.read(name) for name in zd.namelist()
        )
    mb = lambda p: os.path.getsize(p) / 1e6
    json.dump(
        {
            "pandas": pd.__version__,
            "numpy": np.__version__,
            "h5py": h5py.__version__,
            "pandas_to_csv_s": t_csv,
            "numpy_savez_s": t_npz,
            "h5py_s": t_h5,
            "csv_mb": mb(csv_path),
            "npz_mb": mb(npz_out),
            "h5_mb": mb(h5_path),
            "csv_rows": csv_rows,
            "npz_equal": npz_equal,
        },
        sys.stdout,
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()

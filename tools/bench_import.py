#!/usr/bin/env python3
"""Benchmark: import every mesh in ../shared/meshes with dexnet, against trimesh doing the same work.

The peer loads each file with trimesh and applies the same preprocessing dexnet does (merge
duplicate positions, drop degenerate faces and unused vertices, centre on the bounding box, PCA
rotation, orientation by vertex counts, rescale, watertightness, area, volume). Runs alternate
(dexnet, trimesh, dexnet, ...) in fresh processes; medians are reported, with the ratio.

    python3 tools/bench_import.py [--runs 3] [--meshes ../shared/meshes] [--python ~/peers/.venv/bin/python]

The peer's Python needs trimesh and numpy: `cp -r ../shared/peers ~/peers && ~/peers/setup.sh`.
dexnet runs single-threaded (RAYON_NUM_THREADS=1) to match trimesh, and with 2 threads beside it.
"""
import argparse, json, os, statistics, subprocess, sys, tempfile, time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PEER = r'''
import sys, time, json
from pathlib import Path
import numpy as np, trimesh
files = [Path(p) for p in sys.argv[1:]]
t0 = time.perf_counter()
n = 0
for f in files:
    m = trimesh.load(f, force="mesh", process=False)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    m.update_faces(m.nondegenerate_faces())
    m.remove_unreferenced_vertices()
    v = m.vertices - m.bounds.mean(axis=0)
    cov = np.cov((v - v.mean(axis=0)).T, bias=True)
    w, e = np.linalg.eigh(cov)
    r = e[:, ::-1].T
    r[2] = np.cross(r[0], r[1])
    v = v @ r.T
    if (v[:, 2] < 0).sum() > (v[:, 2] > 0).sum(): v[:, 1:] *= -1
    if (v[:, 0] < 0).sum() > (v[:, 0] > 0).sum(): v[:, :2] *= -1
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = (v - (lo + hi) / 2) * (0.1 / (hi - lo).min())
    m.vertices = v
    _ = (m.is_watertight, m.area, m.volume if m.is_watertight else None)
    n += 1
print(json.dumps({"seconds": time.perf_counter() - t0, "meshes": n}))
'''

def mesh_files(root):
    return sorted(str(p) for p in Path(root).rglob("*") if p.is_file() and p.suffix.lower() in {".obj", ".off", ".ply", ".stl"})

def run_dexnet(binary, meshes, threads):
    with tempfile.TemporaryDirectory() as d:
        db = os.path.join(d, "b.redb")
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
        subprocess.run([binary, "--db", db, "init"], check=True, capture_output=True, env=env)
        t0 = time.perf_counter()
        out = subprocess.run([binary, "--db", db, "import", meshes, "--json"], capture_output=True, env=env)
        secs = time.perf_counter() - t0
        doc = json.loads(out.stdout)
        if doc["failed"]:
            sys.exit(f"dexnet failed on {len(doc['failed'])} files: {doc['failed'][:3]}")
        return secs, doc["imported"]

def run_peer(python, files):
    t0 = time.perf_counter()
    out = subprocess.run([python, "-c", PEER, *files], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        sys.exit("trimesh peer failed: " + out.stderr[-2000:])
    doc = json.loads(out.stdout)
    return doc["seconds"], wall, doc["meshes"]

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--meshes", default=str(ROOT.parent / "shared" / "meshes"))
    ap.add_argument("--python", default=os.path.expanduser("~/peers/.venv/bin/python"))
    a = ap.parse_args()
    subprocess.run(["cargo", "build", "--release", "--locked", "--quiet"], cwd=ROOT, check=True)
    binary = str(ROOT / "target" / "release" / "dexnet")
    files = mesh_files(a.meshes)
    d1, d2, pc, pw = [], [], [], []
    for _ in range(a.runs):
        s, n = run_dexnet(binary, a.meshes, 1); d1.append(s)
        c, w, m = run_peer(a.python, files); pc.append(c); pw.append(w)
        s, _ = run_dexnet(binary, a.meshes, 2); d2.append(s)
    med = statistics.median
    print(f"meshes: {n} ({len(files)} files), runs: {a.runs}, medians")
    print(f"dexnet import, 1 thread : {med(d1):7.2f} s  {n / med(d1):8.1f} meshes/s  (whole process, incl. commits)")
    print(f"dexnet import, 2 threads: {med(d2):7.2f} s  {n / med(d2):8.1f} meshes/s")
    print(f"trimesh load+preprocess : {med(pc):7.2f} s  {m / med(pc):8.1f} meshes/s  (compute only; {med(pw):.2f} s whole process)")
    print(f"ratio, 1 thread vs trimesh compute: {med(pc) / med(d1):.1f}x faster")
    print(f"ratio, 2 threads vs trimesh compute: {med(pc) / med(d2):.1f}x faster")

if __name__ == "__main__":
    main()

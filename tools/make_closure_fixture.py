#!/usr/bin/env python3
"""Generate fixtures/closure/: random wrench sets in R^6 with scipy's force-closure answers.

The Rust tests in src/quality/ must agree with every answer here (force closure exactly, the
Ferrari-Canny epsilon to 1e-6 relative). Run from anywhere; it is deterministic (fixed seed):

    python3 tools/make_closure_fixture.py            # rewrites fixtures/closure/wrench_sets.{json,bin}

Needs numpy and scipy. The reference is scipy.spatial.ConvexHull (Qhull), the approach of
Dex-Net's Python code: the origin is strictly inside iff every facet equation [n, b] (unit n,
n.x + b <= 0 inside) has b < -QHULL_TOL, and epsilon = min over facets of -b. Qhull failing on a
flat set (QhullError) means "not in closure". Sets whose origin lies between ON_BOUNDARY and
BOUNDARY_SKIP from the boundary are dropped so every recorded answer is unambiguous.

Sets with the origin ON the boundary (|min -offset| <= ON_BOUNDARY) are kept, as "not in
closure", marked "qhull": "boundary": every soft-finger grasp that is not in closure is one, since
the origin is the midpoint of a contact's two torsional wrenches (0, +-gamma n / rho), so this is
the common negative case of the Monte Carlo loop. Qhull puts them below 1e-15, far from any
genuine epsilon: with this seed no set at all falls between 1e-12 and 1e-6 (the header's
"skipped_near_boundary" counts them).

Kinds of set (sizes 7..30):
  gauss       Gaussian clouds with random anisotropy and shifted means (some contain the origin)
  near        clouds translated so the origin is 3e-6..1e-2 inside or outside a random facet
  contacts2   two soft- or hard-finger contacts, near-antipodal, random mu, l, rho, gamma
  contacts3   three contacts around a sphere, normals roughly inward
  degenerate  sets that are flat by construction (mu = 0 grasps, clouds in a hyperplane through
              the origin, hard-finger two-contact grasps): recorded as not in closure

The contact sets use exactly the formulas of src/quality/wrench.rs (Duff et al. tangent basis,
f_k = n + mu (cos t1 + sin t2), tau_k = ((p - com) / rho) x f_k, torsion +-(gamma / rho) n), and
record their geometry so the Rust test can rebuild the wrenches.

Layout: wrench_sets.bin is every set's wrenches back to back, each wrench 6 little-endian f64
(force then torque); wrench_sets.json lists the sets (offset and count in wrenches).
"""

import argparse
import json
import math
import pathlib
import sys

import numpy as np
import scipy
from scipy.spatial import ConvexHull

try:
    from scipy.spatial import QhullError
except ImportError:  # scipy < 1.8
    from scipy.spatial.qhull import QhullError

SEED = 20160516
FORMAT_VERSION = 1
QHULL_TOL = 1e-12
BOUNDARY_SKIP = 1e-6
ON_BOUNDARY = 1e-12
COUNTS = {"gauss": 410, "near": 180, "contacts2": 280, "contacts3": 160, "degenerate": 60}
ROOT = pathlib.Path(__file__).resolve().parent.parent


def tangent_basis(n):
    """Duff et al. 2017, as wrench::tangent_basis."""
    sign = math.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    t1 = np.array([1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]])
    t2 = np.array([b, sign + n[1] * n[1] * a, -n[1]])
    return t1, t2


def contact_wrenches(point, normal, mu, com, rho, gamma, cone_facets, soft):
    """One contact's wrenches, in wrench::push_contact_wrenches order."""
    n = normal / np.linalg.norm(normal)
    t1, t2 = tangent_basis(n)
    arm = (point - com) / rho
    out = []
    for k in range(cone_facets):
        theta = 2.0 * math.pi * k / cone_facets
        f = n + (t1 * math.cos(theta) + t2 * math.sin(theta)) * mu
        out.append(np.concatenate([f, np.cross(arm, f)]))
    if soft:
        t = n * (gamma / rho)
        out.append(np.concatenate([np.zeros(3), t]))
        out.append(np.concatenate([np.zeros(3), -t]))
    return out


def grasp_wrenches(geometry):
    out = []
    for p, n in zip(geometry["points"], geometry["normals"]):
        out += contact_wrenches(
            np.array(p), np.array(n), geometry["mu"], np.array(geometry["com"]), geometry["rho"],
            geometry["gamma"], geometry["cone_facets"], geometry["soft"])
    return np.array(out)


def scipy_signed(wrenches):
    """min over hull facets of -offset (epsilon when positive), or None when Qhull fails."""
    try:
        hull = ConvexHull(wrenches)
    except QhullError:
        return None
    return float(np.min(-hull.equations[:, -1]))


def scipy_closure(wrenches):
    """The Dex-Net-style Python check, timed by tools/bench_closure.py."""
    try:
        hull = ConvexHull(wrenches)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, -1] < -QHULL_TOL))


def unit(rng, d=3):
    v = rng.normal(size=d)
    return v / np.linalg.norm(v)


def gauss_cloud(rng):
    m = int(rng.integers(7, 31))
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    a = q * rng.uniform(0.3, 2.0, size=6)
    mean = unit(rng, 6) * rng.uniform(0.0, 2.0) * float(np.mean(np.abs(a)))
    return rng.normal(size=(m, 6)) @ a.T + mean


def near_cloud(rng):
    w = gauss_cloud(rng)
    try:
        hull = ConvexHull(w)
    except QhullError:
        return None
    f = int(rng.integers(len(hull.simplices)))
    normal = hull.equations[f, :6]
    foot = w[hull.simplices[f]].mean(axis=0)
    delta = 10.0 ** rng.uniform(math.log10(3e-6), -2.0)
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    # Move the point foot - side * delta * normal (inside for side = +1) to the origin.
    return w - (foot - side * delta * normal)


def two_contact_geometry(rng, mu=None, soft=None):
    half = rng.uniform(0.01, 0.06)
    axis = unit(rng)
    p1 = axis * half + rng.normal(size=3) * 0.01
    p2 = -axis * half + rng.normal(size=3) * 0.01
    line = (p2 - p1) / np.linalg.norm(p2 - p1)
    mu = rng.uniform(0.05, 1.0) if mu is None else mu
    # Tilt each normal off the grasp line by up to 1.5 cone half-angles (plus a few wild ones).
    normals = []
    for d in (line, -line):
        tilt = rng.uniform(0.0, 1.5 * math.atan(mu) + 0.05) if rng.uniform() < 0.9 else rng.uniform(0.0, 2.0)
        side = unit(rng)
        side -= side.dot(d) * d
        side /= np.linalg.norm(side)
        normals.append(d * math.cos(tilt) + side * math.sin(tilt))
    cone_facets = int(rng.choice([8, 8, 8, 4, 5, 6, 7, 10, 13]))
    soft = (rng.uniform() < 0.85) if soft is None else soft
    rho = rng.uniform(0.03, 0.1)
    return {
        "points": [p1.tolist(), p2.tolist()],
        "normals": [normals[0].tolist(), normals[1].tolist()],
        "mu": float(mu),
        "com": (rng.normal(size=3) * 0.005).tolist(),
        "rho": float(rho),
        "gamma": float(2.0 / 3.0 * mu * rng.uniform(0.002, 0.01)) if soft else 0.0,
        "soft": bool(soft),
        "cone_facets": cone_facets,
    }


def three_contact_geometry(rng):
    radius = rng.uniform(0.02, 0.06)
    points, normals = [], []
    for _ in range(3):
        d = unit(rng)
        p = d * radius
        points.append(p.tolist())
        normals.append(((-d) + rng.normal(size=3) * rng.uniform(0.0, 0.6)).tolist())
    soft = bool(rng.uniform() < 0.6)
    cone_facets = int(rng.choice([4, 5, 6, 7, 8])) if soft else int(rng.choice([4, 6, 8, 10]))
    mu = float(rng.uniform(0.05, 0.9))
    return {
        "points": points,
        "normals": [(np.array(n) / np.linalg.norm(n)).tolist() for n in normals],
        "mu": mu,
        "com": (rng.normal(size=3) * 0.005).tolist(),
        "rho": float(rng.uniform(0.03, 0.1)),
        "gamma": float(2.0 / 3.0 * mu * rng.uniform(0.002, 0.01)) if soft else 0.0,
        "soft": soft,
        "cone_facets": cone_facets,
    }


def degenerate_set(rng, i):
    """A set whose hull is flat in exact arithmetic, so the origin is never strictly inside."""
    if i % 3 == 0:
        g = two_contact_geometry(rng, mu=0.0)
        return grasp_wrenches(g), g
    if i % 3 == 1:
        g = two_contact_geometry(rng, soft=False)
        return grasp_wrenches(g), g
    # A cloud around the origin in a random hyperplane (or lower subspace) through it.
    m = int(rng.integers(7, 31))
    k = int(rng.integers(3, 6))
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    return rng.normal(size=(m, k)) @ q[:, :k].T, None


def generate(seed=SEED, scale=1.0):
    rng = np.random.default_rng(seed)
    sets = []
    skipped = {k: 0 for k in COUNTS}
    for kind, count in COUNTS.items():
        count = int(round(count * scale))
        made = 0
        attempt = 0
        while made < count:
            attempt += 1
            geometry = None
            if kind == "gauss":
                w = gauss_cloud(rng)
            elif kind == "near":
                w = near_cloud(rng)
                if w is None:
                    continue
            elif kind == "contacts2":
                geometry = two_contact_geometry(rng)
                w = grasp_wrenches(geometry)
            elif kind == "contacts3":
                geometry = three_contact_geometry(rng)
                w = grasp_wrenches(geometry)
            else:
                w, geometry = degenerate_set(rng, attempt)
            if not 7 <= len(w) <= 30:
                continue
            signed = scipy_signed(w)
            if kind == "degenerate":
                # Qhull must fail or see a flat hull; the answer is "not in closure" either way.
                if signed is not None and signed > BOUNDARY_SKIP:
                    sys.exit(f"qhull reports a flat set as in closure: {signed}")
                closure, epsilon = False, 0.0
            else:
                if signed is not None and ON_BOUNDARY < abs(signed) < BOUNDARY_SKIP:
                    skipped[kind] += 1
                    continue
                closure = signed is not None and signed > QHULL_TOL
                epsilon = signed if closure else 0.0
            qhull = "error" if signed is None else "boundary" if abs(signed) <= ON_BOUNDARY else "ok"
            entry = {"kind": kind, "count": len(w), "closure": closure, "epsilon": epsilon, "qhull": qhull}
            if geometry is not None:
                entry["contacts"] = geometry
            sets.append((entry, np.ascontiguousarray(w, dtype="<f8")))
            made += 1
    return sets, skipped


def write(sets, out_dir, skipped, seed=SEED):
    out_dir.mkdir(parents=True, exist_ok=True)
    offset = 0
    entries = []
    for entry, w in sets:
        entries.append({"offset": offset, **entry})
        offset += len(w)
    (out_dir / "wrench_sets.bin").write_bytes(b"".join(w.tobytes() for _, w in sets))
    header = {
        "format": "dexnet closure fixture: wrench sets with scipy ConvexHull answers",
        "version": FORMAT_VERSION,
        "generator": "tools/make_closure_fixture.py",
        "seed": seed,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "binary": "wrench_sets.bin",
        "layout": "each wrench 6 little-endian f64 (force, torque); offset and count in wrenches",
        "qhull_tol": QHULL_TOL,
        "boundary_skip": BOUNDARY_SKIP,
        "on_boundary": ON_BOUNDARY,
        "skipped_near_boundary": skipped,
    }
    lines = json.dumps(header, indent=1)[:-2] + ',\n "sets": [\n'
    lines += ",\n".join(json.dumps(e, separators=(",", ":")) for e in entries)
    lines += "\n ]\n}\n"
    (out_dir / "wrench_sets.json").write_text(lines)


def read(path):
    """(header, list of (entry, wrenches as an (n, 6) array)) from a wrench_sets.json."""
    path = pathlib.Path(path)
    header = json.loads(path.read_text())
    data = np.fromfile(path.parent / header["binary"], dtype="<f8").reshape(-1, 6)
    return header, [(e, data[e["offset"]:e["offset"] + e["count"]]) for e in header["sets"]]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, default=ROOT / "fixtures" / "closure")
    parser.add_argument("--seed", type=int, default=SEED, help="other seeds make stress sets, not the fixture")
    parser.add_argument("--scale", type=float, default=1.0, help="multiplies the number of sets of each kind")
    args = parser.parse_args()
    sets, skipped = generate(args.seed, args.scale)
    write(sets, args.out, skipped, args.seed)
    n_in = sum(e["closure"] for e, _ in sets)
    sizes = [len(w) for _, w in sets]
    print(f"{len(sets)} sets ({n_in} in closure, {len(sets) - n_in} not), sizes {min(sizes)}..{max(sizes)}, "
          f"{sum(sizes)} wrenches; skipped near the boundary: {skipped}")
    for kind in COUNTS:
        ks = [e for e, _ in sets if e["kind"] == kind]
        print(f"  {kind:11s} {len(ks):4d} sets, {sum(e['closure'] for e in ks):4d} in closure, "
              f"{sum(e['qhull'] == 'error' for e in ks):3d} qhull errors, "
              f"{sum(e['qhull'] == 'boundary' for e in ks):3d} with the origin on the boundary")
    for f in sorted(args.out.iterdir()):
        print(f"  {f}: {f.stat().st_size} bytes")


if __name__ == "__main__":
    main()

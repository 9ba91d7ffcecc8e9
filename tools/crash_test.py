#!/usr/bin/env python3
"""Crash safety: kill `dexnet import` and `dexnet build` with SIGKILL at random moments.

Each trial runs import (of MESHES, into an empty database) or build (of an imported one), chosen
by the seeded RNG, kills it with SIGKILL after a random fraction of that command's uninterrupted
duration, checks that the database opens and `dexnet check` passes, then resumes (import and
build to completion) and requires `check --digest` to equal that of an uninterrupted build.

    python3 tools/crash_test.py [--trials 30] [--seed 1] [--meshes fixtures/meshes] [--fast]
"""
import argparse, json, os, random, shutil, signal, subprocess, sys, tempfile, time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD_ARGS = ["--grasps", "40", "--samples", "100", "--sdf-dim", "64"]

def dexnet(binary, db, *args, check=True):
    r = subprocess.run([binary, "--db", db, *args], capture_output=True, text=True)
    if check and r.returncode != 0:
        sys.exit(f"dexnet {' '.join(args)} failed ({r.returncode}): {r.stderr.strip()}")
    return r

def timed(binary, db, *args):
    t0 = time.perf_counter()
    dexnet(binary, db, *args)
    return time.perf_counter() - t0

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--meshes", default=str(ROOT / "fixtures" / "meshes"))
    a = ap.parse_args()
    subprocess.run(["cargo", "build", "--release", "--locked", "--quiet"], cwd=ROOT, check=True)
    binary = str(ROOT / "target" / "release" / "dexnet")
    rng = random.Random(a.seed)
    with tempfile.TemporaryDirectory() as d:
        ref = os.path.join(d, "ref.redb")
        dexnet(binary, ref, "init")
        t_import = timed(binary, ref, "import", a.meshes)
        t_build = timed(binary, ref, "build", *BUILD_ARGS)
        want = json.loads(dexnet(binary, ref, "check", "--digest", "--json").stdout)["digest"]
        imported = os.path.join(d, "imported.redb")
        dexnet(binary, imported, "init")
        dexnet(binary, imported, "import", a.meshes)
        kills = {"import": 0, "build": 0}
        mismatches = 0
        for trial in range(a.trials):
            # Each trial starts fresh: an empty database for an import, an imported one for a build.
            what = rng.choice(["import", "build"])
            db = os.path.join(d, f"trial{trial}.redb")
            if what == "import":
                dexnet(binary, db, "init")
                args, full = ["import", a.meshes], t_import
            else:
                shutil.copy(imported, db)
                args, full = ["build", *BUILD_ARGS], t_build
            delay = rng.random() * full
            p = subprocess.Popen([binary, "--db", db, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(delay)
            killed = p.poll() is None
            if killed:
                p.send_signal(signal.SIGKILL)
                kills[what] += 1
            p.wait()
            r = dexnet(binary, db, "check", "--json", check=False)
            doc = json.loads(r.stdout or "{}")
            if not doc.get("ok"):
                sys.exit(f"trial {trial}: after killing {what} at {delay:.2f}s the check failed: {r.stdout} {r.stderr}")
            n = doc["objects"]
            # Resume: finish the import and the build, then compare with the uninterrupted run.
            dexnet(binary, db, "import", a.meshes)
            dexnet(binary, db, "build", *BUILD_ARGS)
            got = json.loads(dexnet(binary, db, "check", "--digest", "--json").stdout)["digest"]
            same = got == want
            mismatches += not same
            print(f"trial {trial:2d}: {what:6s} {'killed' if killed else 'finished'} at {delay:5.2f}s "
                  f"({n} objects after the kill), check ok, resumed digest {'matches' if same else 'DIFFERS'}", flush=True)
            os.remove(db)
        print(f"{a.trials} trials: {kills['import']} imports and {kills['build']} builds killed mid-way; "
              f"{a.trials - mismatches} of {a.trials} resumed to the uninterrupted digest")
        sys.exit(0 if mismatches == 0 else 1)

if __name__ == "__main__":
    main()

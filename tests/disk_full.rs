//! A full disk loses nothing (issue 13, item 6): `import`, `build`, `merge`, `migrate` and
//! `export` run on a small tmpfs filled to a few hundred KiB short of full, so each runs out of
//! room partway. Each must stop with one line on stderr saying the disk is full, leave a database
//! that `check` passes on the still-full disk (an export leaves nothing under its name), and,
//! once the room is back, the same command finishes with the records (or bytes) of a run that
//! never met the limit. Mounting needs root (CI runs as root); elsewhere the test says it is
//! skipped and why.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::*;

const FAST: &[&str] = &["--grasps", "20", "--samples", "50", "--sdf-dim", "40"];

/// A tmpfs mounted over a folder, unmounted when dropped (lazily, so that a failed assertion
/// with files still open cannot leave it behind).
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    /// 8 MiB is room for every input; [`Tmpfs::fill_leaving`] then sets how much is left.
    fn mount(dir: &Path) -> Result<Tmpfs, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=8m", "tmpfs"])
            .arg(dir)
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if !o.status.success() {
            return Err(format!("`mount -t tmpfs` failed: {}", stderr(&o).trim()));
        }
        Ok(Tmpfs { dir: dir.to_path_buf() })
    }

    fn filler(&self) -> PathBuf {
        self.dir.join("filler")
    }

    /// Fills the file system with zeros, then gives back `room_kib` (a multiple of the 4 KiB
    /// page), so exactly that much is left whatever the inputs occupy.
    fn fill_leaving(&self, room_kib: u64) {
        let mut f = std::fs::File::create(self.filler()).unwrap();
        let chunk = vec![0u8; 64 << 10];
        let e = loop {
            if let Err(e) = f.write_all(&chunk) {
                break e;
            }
        };
        assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "filling the tmpfs: {e}");
        let len = f.metadata().unwrap().len() / 4096 * 4096;
        assert!(len > room_kib << 10, "the tmpfs has less than {room_kib} KiB to give back");
        f.set_len(len - (room_kib << 10)).unwrap();
    }

    /// The room comes back: the filler goes.
    fn free(&self) {
        std::fs::remove_file(self.filler()).unwrap();
    }

    /// The names in the mounted folder besides the filler.
    fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n != "filler")
            .collect();
        v.sort();
        v
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.dir).output();
    }
}

/// The command failed for want of room, saying so in one line that names `what`.
fn assert_disk_full(o: &Output, what: &Path, command: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{command} on a full disk: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{command} on a full disk printed more than one line: {err}");
    let want = format!("the disk holding {} is full", what.display());
    assert!(
        lines[0].contains(&want) && lines[0].contains("run the same command again"),
        "{command} on a full disk: {err}"
    );
}

fn succeeds(o: Output, command: &str) -> Output {
    assert!(o.status.success(), "{command}: {}", stderr(&o));
    o
}

/// `check --json` on the file, with the disk still full.
fn check(db: &Path) -> serde_json::Value {
    json(&run_dexnet(db, &["check", "--json"]))
}

fn assert_checks(db: &Path, command: &str) {
    let doc = check(db);
    assert_eq!(doc["ok"], true, "after {command} ran out of disk: {doc}");
}

fn digest(db: &Path) -> String {
    let doc = json(&run_dexnet(db, &["check", "--digest", "--json"]));
    assert_eq!(doc["ok"], true, "{doc}");
    doc["digest"].as_str().unwrap().to_string()
}

/// How many objects have `stage`, from `ls --json`.
fn with_stage(db: &Path, stage: &str) -> usize {
    let ls = json(&succeeds(run_dexnet(db, &["ls", "--json"]), "ls"));
    ls["objects"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| o["stages"].as_array().unwrap().iter().any(|s| s == stage))
        .count()
}

fn meshes() -> String {
    fixtures().join("meshes").to_str().unwrap().to_string()
}

/// The runs that never meet the limit, on the ordinary disk.
struct Reference {
    imported: PathBuf,
    built: PathBuf,
    shards: [PathBuf; 2],
    objects: usize,
}

fn reference(dir: &Path) -> Reference {
    let imported = dir.join("imported.redb");
    succeeds(run_dexnet(&imported, &["init"]), "init");
    succeeds(run_dexnet(&imported, &["import", &meshes()]), "import");
    let built = dir.join("built.redb");
    std::fs::copy(&imported, &built).unwrap();
    let mut args = vec!["build"];
    args.extend(FAST);
    succeeds(run_dexnet(&built, &args), "build");
    let shards = [0, 1].map(|i| {
        let out = dir.join(format!("shard-{i}.redb"));
        let share = format!("{i}/2");
        let mut a = vec!["build", "--shard", &share, "--shard-out", out.to_str().unwrap()];
        a.extend(FAST);
        succeeds(run_dexnet(&imported, &a), "build --shard");
        out
    });
    let objects = with_stage(&imported, "mesh");
    Reference { imported, built, shards, objects }
}

#[test]
fn a_full_disk_stops_each_writing_command_and_the_same_command_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let disk = match Tmpfs::mount(&tmp.path().join("probe")) {
        Ok(d) => d,
        Err(why) => {
            eprintln!("disk_full: skipped: {why} (mounting a small tmpfs needs root)");
            return;
        }
    };
    drop(disk);
    let r = reference(tmp.path());
    assert!(r.objects >= 10, "the fixture meshes are the workload: {}", r.objects);

    import(tmp.path(), &r);
    build(tmp.path(), &r);
    merge(tmp.path(), &r);
    migrate(tmp.path());
    export(tmp.path(), &r);
    sdf_file(tmp.path());
}

/// `dexnet sdf` writes beside the target and renames: a full disk leaves neither file.
fn sdf_file(base: &Path) {
    let disk = Tmpfs::mount(&base.join("sdf")).unwrap();
    let mesh = fixtures().join("meshes/sphere_r04.off");
    disk.fill_leaving(256);
    for name in ["g.npz", "g.npy", "g.sdf"] {
        let out = disk.dir.join(name);
        let o = Command::new(env!("CARGO_BIN_EXE_dexnet"))
            .args(["sdf", mesh.to_str().unwrap(), "--dim", "64", "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "sdf {name} on a full disk: {err}");
        assert_eq!(err.lines().count(), 1, "sdf {name}: {err}");
        assert!(
            err.contains(name)
                && err.contains("the disk is full")
                && err.contains("run the same command again"),
            "sdf {name} on a full disk: {err}"
        );
        assert_eq!(disk.names(), Vec::<String>::new(), "sdf {name} left files behind");
    }
    disk.free();
    let out = disk.dir.join("g.npz");
    let o = Command::new(env!("CARGO_BIN_EXE_dexnet"))
        .args(["sdf", mesh.to_str().unwrap(), "--dim", "64", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    succeeds(o, "sdf after freeing space");
}

/// Import commits object by object: some are in when the disk fills, the rest come with the
/// second run.
fn import(base: &Path, r: &Reference) {
    let disk = Tmpfs::mount(&base.join("import")).unwrap();
    let db = disk.dir.join("d.redb");
    succeeds(run_dexnet(&db, &["init"]), "init");
    disk.fill_leaving(128);
    assert_disk_full(&run_dexnet(&db, &["import", &meshes()]), &db, "import");
    assert_checks(&db, "import");
    let done = with_stage(&db, "mesh");
    assert!(0 < done && done < r.objects, "import stopped after {done} of {} objects", r.objects);
    disk.free();
    succeeds(run_dexnet(&db, &["import", &meshes()]), "import after freeing space");
    assert_eq!(digest(&db), digest(&r.imported), "a resumed import holds other records");
}

/// Build commits each object's stage on its own; the rerun computes only what is missing.
fn build(base: &Path, r: &Reference) {
    let disk = Tmpfs::mount(&base.join("build")).unwrap();
    let db = disk.dir.join("d.redb");
    std::fs::copy(&r.imported, &db).unwrap();
    disk.fill_leaving(256);
    let mut args = vec!["build"];
    args.extend(FAST);
    assert_disk_full(&run_dexnet(&db, &args), &db, "build");
    assert_checks(&db, "build");
    let done = with_stage(&db, "sdf");
    assert!(0 < done && done < r.objects, "build stopped with {done} of {} grids", r.objects);
    disk.free();
    succeeds(run_dexnet(&db, &args), "build after freeing space");
    assert_eq!(digest(&db), digest(&r.built), "a resumed build holds other records");
}

/// Merge folds one shard per transaction: the first is in when the disk fills.
fn merge(base: &Path, r: &Reference) {
    let disk = Tmpfs::mount(&base.join("merge")).unwrap();
    let db = disk.dir.join("d.redb");
    std::fs::copy(&r.imported, &db).unwrap();
    disk.fill_leaving(320);
    let shards: Vec<&str> = r.shards.iter().map(|s| s.to_str().unwrap()).collect();
    let mut args = vec!["merge"];
    args.extend(&shards);
    assert_disk_full(&run_dexnet(&db, &args), &db, "merge");
    assert_checks(&db, "merge");
    let done = with_stage(&db, "sdf");
    assert!(0 < done && done < r.objects, "merge stopped with {done} of {} grids", r.objects);
    disk.free();
    succeeds(run_dexnet(&db, &args), "merge after freeing space");
    // Shards merged equal one build (`shard::four_shards_merged_equal_one_build`).
    assert_eq!(digest(&db), digest(&r.built), "a resumed merge holds other records");
}

/// Migrate is one transaction: out of room, the file stays schema 1, whole.
fn migrate(base: &Path) {
    let reference = base.join("migrated.redb");
    std::fs::copy(fixtures().join("db/v1.redb"), &reference).unwrap();
    succeeds(run_dexnet(&reference, &["migrate"]), "migrate");

    let disk = Tmpfs::mount(&base.join("migrate")).unwrap();
    let db = disk.dir.join("d.redb");
    sparse_copy(&fixtures().join("db/v1.redb"), &db);
    disk.fill_leaving(4);
    assert_disk_full(&run_dexnet(&db, &["migrate"]), &db, "migrate");
    let doc = check(&db);
    assert_eq!(
        doc["problems"],
        serde_json::json!(["schema version is 1, expected 2: run `dexnet migrate` to upgrade it"]),
        "after migrate ran out of disk the file is schema 1, nothing else wrong: {doc}"
    );
    let o = run_dexnet(&db, &["ls"]);
    assert!(stderr(&o).contains("schema version 1"), "{}", stderr(&o));
    disk.free();
    succeeds(run_dexnet(&db, &["migrate"]), "migrate after freeing space");
    assert_eq!(digest(&db), digest(&reference), "a rerun migration holds other records");
}

/// An export writes under a temporary name and renames at the end: out of room, there is no
/// file under the name asked for, and nothing else either.
fn export(base: &Path, r: &Reference) {
    let normal = base.join("exports");
    std::fs::create_dir_all(&normal).unwrap();
    let disk = Tmpfs::mount(&base.join("export")).unwrap();
    let formats = [("npz", "grasps.npz", true), ("acronym", "acronym", false)];
    let export = |format: &str, out: &Path, sdf: bool| {
        let mut args = vec!["export", "--format", format, "--out", out.to_str().unwrap()];
        if sdf {
            args.push("--sdf");
        }
        run_dexnet(&r.built, &args)
    };
    disk.fill_leaving(256);
    for (format, name, sdf) in formats {
        let out = disk.dir.join(name);
        let o = export(format, &out, sdf);
        assert_disk_full(&o, &disk.dir, &format!("export {format}"));
        assert!(stderr(&o).contains(&format!("nothing was written to {}", out.display())));
        assert_eq!(disk.names(), Vec::<String>::new(), "export {format} left files behind");
    }
    disk.free();
    for (format, name, sdf) in formats {
        let out = disk.dir.join(name);
        succeeds(export(format, &out, sdf), "export after freeing space");
        let want = normal.join(name);
        succeeds(export(format, &want, sdf), "export on the ordinary disk");
        assert!(tree(&out) == tree(&want), "export {format} after freeing space differs");
    }
}

/// Copies a file leaving its zeroed pages as holes, as `cp` does. The fixture's free pages are
/// zeros: copied densely they would hold the few new records of its migration, which would then
/// never need the disk; as holes, writing them needs room, as in a file grown by redb's regions.
fn sparse_copy(from: &Path, to: &Path) {
    use std::io::{Seek, SeekFrom};
    let bytes = std::fs::read(from).unwrap();
    let mut f = std::fs::File::create(to).unwrap();
    for (i, page) in bytes.chunks(4096).enumerate() {
        if page.iter().any(|&b| b != 0) {
            f.seek(SeekFrom::Start(i as u64 * 4096)).unwrap();
            f.write_all(page).unwrap();
        }
    }
    f.set_len(bytes.len() as u64).unwrap();
}

/// Every file under `p` (or `p` itself) with its bytes, by relative path.
fn tree(p: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, p: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        if p.is_dir() {
            let mut entries: Vec<PathBuf> =
                std::fs::read_dir(p).unwrap().map(|e| e.unwrap().path()).collect();
            entries.sort();
            for e in entries {
                walk(root, &e, out);
            }
        } else {
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            out.push((rel, std::fs::read(p).unwrap()));
        }
    }
    let mut out = Vec::new();
    walk(p, p, &mut out);
    out
}

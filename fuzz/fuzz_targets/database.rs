//! A whole database file from hostile bytes, read the way `ls`, `show` and `check` read it.
//!
//! Two modes, by the input's first bytes:
//! - a redb file (it starts with redb's magic): written as is, then opened;
//! - anything else: a list of table entries `[table][key len: u8][key][value len: u16 LE][value]`
//!   written with redb itself into a fresh dexnet database, so the file is valid redb and the
//!   hostile part is what the records and their cross-references say.
//!
//! Opening, checking, digesting and reading every object must end in a value or an error. A
//! panic inside redb is tolerated, as the cli does: it can only come from a damaged file, and the
//! cli reports it as such (see `cli::run`). Any other panic is a bug and aborts.
#![no_main]

use std::path::PathBuf;
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

use dexnet::pipeline::check;
use dexnet::store::{Access, SCHEMA_VERSION, Store, meta, tables};
use libfuzzer_sys::fuzz_target;

static IN_REDB: AtomicBool = AtomicBool::new(false);
static HOOK: Once = Once::new();

fn path() -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    dir.join(format!("dexnet-fuzz-{}.redb", std::process::id()))
}

/// Writes the entries of a structured input into a fresh database at `path`.
fn write_entries(
    path: &std::path::Path,
    mut data: &[u8],
) -> Result<(), Box<dyn std::error::Error>> {
    // What `Store::create` writes, in the same transaction as the entries (one file creation per
    // input keeps the target fast); an entry for table 0 may then overwrite any of it.
    let db = redb::Database::builder().set_cache_size(1 << 20).create(path)?;
    let txn = db.begin_write()?;
    {
        let mut meta = txn.open_table(tables::META)?;
        meta::write_u32(&mut meta, meta::SCHEMA_VERSION_KEY, SCHEMA_VERSION)?;
        meta::write_u64(&mut meta, meta::GENERATION_KEY, 1)?;
        meta::write_str(&mut meta, meta::TOOL_VERSION_KEY, meta::TOOL_VERSION)?;
        meta::write_str(&mut meta, meta::CREATED_BY_KEY, meta::TOOL_VERSION)?;
        let mut objects = txn.open_table(tables::OBJECTS)?;
        let mut meshes = txn.open_table(tables::MESHES)?;
        let mut sdfs = txn.open_table(tables::SDFS)?;
        let mut grasps = txn.open_table(tables::GRASPS)?;
        let mut releases = txn.open_table(tables::RELEASES)?;
        let mut blobs = txn.open_table(tables::BLOBS)?;
        while let [table, klen, rest @ ..] = data {
            let klen = usize::from(*klen);
            if rest.len() < klen + 2 {
                break;
            }
            let (key, rest) = rest.split_at(klen);
            let vlen = usize::from(u16::from_le_bytes([rest[0], rest[1]])).min(rest.len() - 2);
            let (value, rest) = rest[2..].split_at(vlen);
            data = rest;
            let k = String::from_utf8_lossy(key);
            let k = k.as_ref();
            match table % 7 {
                0 => drop(meta.insert(k, value)?),
                1 => drop(objects.insert(k, value)?),
                2 => drop(meshes.insert(k, value)?),
                3 => drop(sdfs.insert(k, value)?),
                4 => drop(grasps.insert(k, value)?),
                5 => drop(releases.insert(k, value)?),
                _ => drop(blobs.insert(key, value)?),
            }
        }
    }
    txn.commit()?;
    Ok(())
}

/// Everything the read-only commands do with a database.
fn read_all(path: &std::path::Path) {
    let Ok(store) = Store::open(path, Access::Read) else { return };
    let Ok(r) = store.read() else { return };
    let _ = r.meta();
    let _ = check::run(&r);
    let _ = r.digest();
    let _ = r.object_count();
    if let Ok(objects) = r.objects_checked() {
        for (key, _) in objects {
            let _ = r.object(&key);
            let _ = r.stages(&key);
            let _ = r.object_bytes(&key);
            let _ = r.grasps(&key);
        }
    }
    if let Ok(releases) = r.releases() {
        for rel in releases {
            for e in &rel.objects {
                let _ = r.release_object(e);
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    HOOK.call_once(|| {
        // Replaces libFuzzer's abort-on-panic hook: a panic in redb is the damaged-file case the
        // cli reports cleanly; anything else still aborts here, with its message.
        std::panic::set_hook(Box::new(|info| {
            let in_redb = info.location().is_some_and(|l| l.file().contains("redb-"));
            IN_REDB.store(in_redb, Ordering::SeqCst);
            if !in_redb {
                eprintln!("{info}");
                std::process::abort();
            }
        }));
    });
    let path = path();
    let _ = std::fs::remove_file(&path);
    if data.starts_with(b"redb") {
        if std::fs::write(&path, data).is_err() {
            return;
        }
    } else if std::panic::catch_unwind(|| write_entries(&path, data)).map_or(true, |r| r.is_err()) {
        let _ = std::fs::remove_file(&path);
        return;
    }
    let _ = std::panic::catch_unwind(|| read_all(&path));
    let _ = std::fs::remove_file(&path);
});

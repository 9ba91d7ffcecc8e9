//! Array-job builds (DESIGN 5): each job takes the objects whose stable key hash falls in its
//! share, builds them in a shard file of its own, and `merge` folds shard files back into the
//! dataset, one transaction per shard, idempotently. A shard build and a single-machine build of
//! the same inputs give identical records, because every random stream derives from the seed and
//! the object's content only. A shard build that finishes marks its file built
//! ([`SHARD_BUILT_KEY`]); a killed one leaves it unmarked, so `merge` and `dexnet shards status`
//! (`shard_status`) tell a finished shard from one to resubmit.

use std::path::Path;

use std::path::PathBuf;

use super::Progress;
pub use super::build::BUILD_PARAMS_KEY;
use super::options::BuildOptions;
pub use super::options::SHARD_KEY;
use super::stage::BuildReport;
use super::stages::embedding::database_model_id;
use super::stages::index::{IndexStageError, RefreshReport, refresh_store};
use crate::store::{Access, ReadTx, Store, StoreError};

/// Share `index` of `count` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum ShardError {
    #[error("shard {0:?} is not of the form I/N with 0 <= I < N")]
    Malformed(String),
    #[error(
        "no shard index in the environment: set SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with --shards N, or pass --shard I/N"
    )]
    NoEnvironment,
    #[error("JOB_COMPLETION_INDEX is set but the shard count is not: pass --shards N")]
    NoCount,
    #[error(
        "SLURM_ARRAY_TASK_ID {id} is not a shard index below --shards {count}: with --shards the array task ids are the shard indices, so submit `sbatch --array=0-{last}`",
        last = count.saturating_sub(1)
    )]
    TaskIdTooLarge { id: u32, count: u32 },
    #[error(
        "the Slurm array is not one range (task ids {min}..{max} but {count} tasks): a resubmission of some tasks? pass --shards N, the whole array's shard count, so the task ids are the shard indices"
    )]
    SparseArray { min: u32, max: u32, count: u32 },
}

impl Shard {
    /// Parses `I/N`.
    pub fn parse(s: &str) -> Result<Shard, ShardError> {
        let bad = || ShardError::Malformed(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) =
            (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The share a scheduler gave this process: Slurm job arrays or Kubernetes Indexed Jobs
    /// (`JOB_COMPLETION_INDEX`, of `count`). With `count` (`--shards N`), a Slurm task id is the
    /// shard index itself, so resubmitting a few ids (`sbatch --array=3,17-18`) builds exactly
    /// those shards. Without it the array must be one range: `SLURM_ARRAY_TASK_ID` minus
    /// `SLURM_ARRAY_TASK_MIN`, of `SLURM_ARRAY_TASK_COUNT` (a resubmitted subset would otherwise
    /// be taken for a smaller array and build the wrong shares).
    pub fn from_env(
        get: impl Fn(&str) -> Option<String>,
        count: Option<u32>,
    ) -> Result<Shard, ShardError> {
        let num = |k: &str| get(k).and_then(|v| v.trim().parse::<u32>().ok());
        if let Some(id) = num("SLURM_ARRAY_TASK_ID") {
            if let Some(n) = count {
                if n == 0 {
                    return Err(ShardError::Malformed(format!("{id}/{n}")));
                }
                if id >= n {
                    return Err(ShardError::TaskIdTooLarge { id, count: n });
                }
                return Ok(Shard { index: id, count: n });
            }
            let min = num("SLURM_ARRAY_TASK_MIN").unwrap_or(0);
            let n = num("SLURM_ARRAY_TASK_COUNT").ok_or(ShardError::NoEnvironment)?;
            if let Some(max) = num("SLURM_ARRAY_TASK_MAX")
                && max.checked_sub(min).map(|d| d as u64 + 1) != Some(n as u64)
            {
                return Err(ShardError::SparseArray { min, max, count: n });
            }
            let i = id.checked_sub(min).ok_or_else(|| {
                ShardError::Malformed(format!("{id} (below SLURM_ARRAY_TASK_MIN {min})"))
            })?;
            return Shard::parse(&format!("{i}/{n}"));
        }
        if let Some(i) = num("JOB_COMPLETION_INDEX") {
            let n = count.ok_or(ShardError::NoCount)?;
            return Shard::parse(&format!("{i}/{n}"));
        }
        Err(ShardError::NoEnvironment)
    }

    /// Whether `key` belongs to this share (a stable hash of the key, not of its position).
    pub fn contains(&self, key: &str) -> bool {
        shard_of(key, self.count) == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The share of `key` among `count`: BLAKE3 of the key, first 8 bytes little-endian, mod count.
pub fn shard_of(key: &str, count: u32) -> u32 {
    let h = blake3::hash(key.as_bytes());
    let mut b = [0u8; 8];
    b.copy_from_slice(&h.as_bytes()[..8]);
    (u64::from_le_bytes(b) % count as u64) as u32
}

/// `meta` key a shard build writes when it ran to its end: `{"params": P, "stages": [...]}`, the
/// build parameters it finished with and the stages that ran. [`open_shard`] clears it, so a
/// build killed (or stopped) after it began leaves the file unmarked.
pub const SHARD_BUILT_KEY: &str = "shard_built";

/// How far the build of one shard file got, from its `meta` table alone.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Completion {
    /// The file names no share and holds nothing: created, then killed before the first copy.
    Empty,
    /// The file is another share's (`Some`), or not a shard file at all (`None`).
    OtherShare(Option<String>),
    /// The share's objects are copied in (or being copied); the build has not begun.
    NotBuilt,
    /// The build began but did not run to its end (killed or stopped), or the file was built
    /// again since with other parameters.
    Unfinished,
    /// The build ran to its end with `params`, running `stages`.
    Built { params: String, stages: Vec<String> },
}

impl Completion {
    /// What is wrong with an unfinished file, in words (empty for a built one).
    pub fn describe(&self) -> String {
        match self {
            Completion::Empty => "created but nothing copied into it (killed at once)".into(),
            Completion::OtherShare(Some(s)) => format!("it holds share {s}"),
            Completion::OtherShare(None) => "it is not a shard file (no share recorded)".into(),
            Completion::NotBuilt => "killed while copying the share's objects in".into(),
            Completion::Unfinished => "its build did not finish (killed or stopped)".into(),
            Completion::Built { .. } => String::new(),
        }
    }
}

/// How far the shard file read by `r` got; `want` is the share it should hold (`None`: any).
pub fn completion(r: &ReadTx, want: Option<Shard>) -> Result<Completion, StoreError> {
    let Some(share) = r.meta_str(SHARD_KEY)? else {
        return Ok(if r.object_count()? == 0 {
            Completion::Empty
        } else {
            Completion::OtherShare(None)
        });
    };
    if let Some(w) = want
        && share != w.to_string()
    {
        return Ok(Completion::OtherShare(Some(share)));
    }
    let Some(params) = r.meta_str(BUILD_PARAMS_KEY)? else { return Ok(Completion::NotBuilt) };
    let mark: Option<serde_json::Value> =
        r.meta_str(SHARD_BUILT_KEY)?.and_then(|m| serde_json::from_str(&m).ok());
    let Some(mark) = mark.filter(|m| m["params"].as_str() == Some(params.as_str())) else {
        return Ok(Completion::Unfinished);
    };
    let stages = mark["stages"]
        .as_array()
        .map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
        .unwrap_or_default();
    Ok(Completion::Built { params, stages })
}

/// Marks the shard file `store` built after a build with `opts` that ran to its end over every
/// object (not stopped, no `--objects` filter), recording the stages that ran. True if marked.
pub fn record_built(
    store: &Store,
    opts: &BuildOptions,
    report: &BuildReport,
) -> Result<bool, StoreError> {
    if report.stopped || !opts.objects.is_empty() || !report.unmatched.is_empty() {
        return Ok(false);
    }
    let stages: Vec<&str> = super::stages::names()
        .into_iter()
        .filter(|n| opts.runs(n) && !report.errors.iter().any(|(s, _)| s == n))
        .collect();
    let params = super::stages::build_params(opts);
    let mark = serde_json::json!({"params": params, "stages": stages}).to_string();
    let mut tx = store.write()?;
    tx.set_meta_str(SHARD_BUILT_KEY, &mark)?;
    tx.commit()?;
    Ok(true)
}

/// Copies the objects of `shard` from `source` into the shard file `dest` (one transaction per
/// object; objects already there unchanged are skipped), so the shard can be built on its own.
/// Returns how many objects the share has.
pub fn fill_shard(
    source: &Store,
    dest: &Store,
    shard: Shard,
    progress: &dyn Progress,
) -> Result<usize, StoreError> {
    let have = dest.read()?.meta_str(SHARD_KEY)?;
    if have.is_none() {
        let mut tx = dest.write()?;
        tx.set_meta_str(SHARD_KEY, &shard.to_string())?;
        tx.commit()?;
    }
    let src = source.read()?;
    let keys: Vec<String> =
        src.objects()?.into_iter().map(|o| o.key).filter(|k| shard.contains(k)).collect();
    progress.start("sharding", keys.len() as u64);
    for key in &keys {
        let existing = dest.read()?.object(key)?;
        let Some(obj) = src.object_bytes(key)? else { continue };
        if existing.as_ref().map(|e| e.content_hash) != Some(obj.record.content_hash) {
            let mut tx = dest.write()?;
            tx.put_object_bytes(&obj)?;
            tx.commit()?;
        }
        progress.advance(1);
    }
    progress.finish();
    Ok(keys.len())
}

/// Why a shard was not merged.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MergeError {
    #[error(
        "shard {path} has not been built (no build parameters in it): run `dexnet build --shard I/N` first"
    )]
    NotBuilt { path: String },
    #[error("shard {path} was built with other parameters than {other}: {theirs} versus {ours}")]
    Parameters { path: String, other: String, theirs: String, ours: String },
    #[error(
        "object {key} in shard {path} has other content than the database's (re-imported since?); rebuild the shard"
    )]
    Conflict { path: String, key: String },
    #[error(
        "not merging anything: {list}; {}, then merge all the shards again (`dexnet shards status --shards N DIR` lists what is left)",
        if indices.is_empty() {
            "resubmit the tasks that write them".to_string()
        } else {
            format!(
                "resubmit {} (`sbatch --array={indices}`, or `dexnet build --shard I/{count}` each)",
                if indices.contains([',', '-']) { "them" } else { "it" }
            )
        }
    )]
    Incomplete { list: String, indices: String, count: u32 },
    #[error(
        "not merging anything: shard{} {indices} of {count} {} not among the files given (never started, or elsewhere); build {} (`sbatch --array={indices}`) and merge all of them, or pass --allow-missing to merge these now",
        if indices.contains([',', '-']) { "s" } else { "" },
        if indices.contains([',', '-']) { "are" } else { "is" },
        if indices.contains([',', '-']) { "them" } else { "it" }
    )]
    MissingShards { indices: String, count: u32 },
    #[error(
        "not merging anything: {first} is shard {first_share} and {other} is shard {other_share}, of arrays of different sizes; merge one array's shards"
    )]
    MixedArrays { first: String, first_share: String, other: String, other_share: String },
    #[error(
        "not merging anything: the shards ran different stages ({list}); rebuild the odd ones with the same stages (where the embedding stage did not run, is ONNX Runtime installed?)"
    )]
    Stages { list: String },
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Indices as `sbatch --array=` takes them: sorted, runs compacted (`1,3-5,9`).
pub fn index_ranges(indices: &[u32]) -> String {
    let mut v = indices.to_vec();
    v.sort_unstable();
    v.dedup();
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        out.push(if i == j { v[i].to_string() } else { format!("{}-{}", v[i], v[j]) });
        i = j + 1;
    }
    out.join(",")
}

/// What merging one shard did.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct MergeReport {
    pub added: usize,
    pub updated: usize,
    pub unchanged: usize,
}

/// Folds `shard` into `target` in one transaction. Objects and stages already identical are
/// left alone, so merging the same shard twice changes nothing (not even the generation).
pub fn merge(target: &Store, shard: &Store, shard_path: &Path) -> Result<MergeReport, MergeError> {
    let path = shard_path.display().to_string();
    let s = shard.read()?;
    let theirs =
        s.meta_str(BUILD_PARAMS_KEY)?.ok_or_else(|| MergeError::NotBuilt { path: path.clone() })?;
    let ours = target.read()?.meta_str(BUILD_PARAMS_KEY)?;
    if let Some(ours) = &ours
        && *ours != theirs
    {
        return Err(MergeError::Parameters {
            path,
            other: format!("the database {}", target.path().display()),
            theirs,
            ours: ours.clone(),
        });
    }
    let (their_model, our_model) = (database_model_id(&s)?, database_model_id(&target.read()?)?);
    if their_model != our_model {
        return Err(MergeError::Parameters {
            path,
            other: format!("the database {}", target.path().display()),
            theirs: format!("embedding model {their_model}"),
            ours: format!("embedding model {our_model}"),
        });
    }
    let mut report = MergeReport::default();
    let mut tx = target.write()?;
    let t = target.read()?;
    for o in s.objects()? {
        let Some(obj) = s.object_bytes(&o.key)? else { continue };
        match t.object_bytes(&o.key)? {
            None => report.added += 1,
            Some(mine) if mine.record.content_hash != obj.record.content_hash => {
                return Err(MergeError::Conflict { path, key: o.key });
            }
            Some(mine) => {
                if mine.mesh == obj.mesh
                    && mine.sdf == obj.sdf
                    && mine.grasps == obj.grasps
                    && mine.features == obj.features
                    && mine.approaches == obj.approaches
                    && same_pooled(&mine.embedding, &obj.embedding)
                {
                    report.unchanged += 1;
                    continue;
                }
                report.updated += 1;
            }
        }
        tx.put_object_bytes(&obj)?;
    }
    if report.added + report.updated > 0 || ours.is_none() {
        tx.set_meta_str(BUILD_PARAMS_KEY, &theirs)?;
        tx.commit()?;
    }
    Ok(report)
}

/// Whether two stored embedding records hold the same pooled features from the same model and
/// content, whatever PCA projected them: a shard's records are never projected (the merged
/// database's index stage does that), so comparing bytes would make every re-merge an update.
fn same_pooled(a: &Option<Vec<u8>>, b: &Option<Vec<u8>>) -> bool {
    let strip = |bytes: &[u8]| {
        crate::records::from_bytes::<crate::records::v1::EmbeddingRecord>(bytes).ok().map(
            |mut e| {
                e.pca_id = None;
                e.embedding.clear();
                e
            },
        )
    };
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a == b || strip(a).is_some_and(|x| Some(x) == strip(b)),
        _ => false,
    }
}

/// The shard file a share builds into by default: beside the database, `NAME.shard-I-of-N.redb`.
pub fn default_shard_path(db: &Path, shard: Shard) -> PathBuf {
    let stem = db.file_stem().map_or_else(|| "dexnet".into(), |s| s.to_string_lossy().into_owned());
    db.with_file_name(format!("{stem}.shard-{}-of-{}.redb", shard.index, shard.count))
}

/// Why a shard file could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ShardSetupError {
    #[error("{} is the shard file of share {have}, not {want}", path.display())]
    OtherShare { path: PathBuf, have: String, want: Shard },
    #[error("cannot {what} {}: {source}", path.display())]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Opens (or creates) the shard file `out` of `shard` and copies the share's objects into it from
/// the database `db`, which is only read (so every array task can open it at once). Returns the
/// shard file, ready for `build::run`.
pub fn open_shard(
    db: &Path,
    shard: Shard,
    out: &Path,
    progress: &dyn Progress,
) -> Result<Store, ShardSetupError> {
    let dest = if out.exists() { open_for_writing(out)? } else { create_shard_file(out, shard)? };
    if let Some(have) = dest.read()?.meta_str(SHARD_KEY)?
        && have != shard.to_string()
    {
        return Err(ShardSetupError::OtherShare { path: out.to_path_buf(), have, want: shard });
    }
    // From here until `record_built` the file is unfinished: a kill leaves it unmarked.
    if dest.read()?.meta_str(SHARD_BUILT_KEY)?.is_some_and(|m| !m.is_empty()) {
        let mut tx = dest.write()?;
        tx.set_meta_str(SHARD_BUILT_KEY, "")?;
        tx.commit()?;
    }
    let source = Store::open(db, Access::Read)?;
    fill_shard(&source, &dest, shard, progress)?;
    Ok(dest)
}

/// Creates the shard file `out` of `shard` whole: under a temporary name (`NAME.creating`, which
/// no `*.redb` glob takes) until it records its share, then renamed. A task killed while redb
/// creates the file therefore leaves no `out` that is not a dexnet file or names no share, and
/// its resubmission starts afresh. The first task of an array to start makes the folder.
fn create_shard_file(out: &Path, shard: Shard) -> Result<Store, ShardSetupError> {
    let io = |what, path: &Path| {
        let path = path.to_path_buf();
        move |source| ShardSetupError::Io { what, path, source }
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        std::fs::create_dir_all(dir).map_err(io("make the shard folder", dir))?;
    }
    let name = out.file_name().map_or_else(|| "shard".into(), |n| n.to_string_lossy().into_owned());
    let tmp = out.with_file_name(format!("{name}.creating"));
    if tmp.exists() {
        std::fs::remove_file(&tmp).map_err(io("remove the unfinished", &tmp))?;
    }
    {
        let store = Store::create(&tmp)?;
        let mut tx = store.write()?;
        tx.set_meta_str(SHARD_KEY, &shard.to_string())?;
        tx.commit()?;
    }
    std::fs::rename(&tmp, out).map_err(io("rename the new shard file to", out))?;
    Ok(open_for_writing(out)?)
}

/// Opens an existing shard file for writing. `dexnet shards status` and `merge` hold shard files
/// open read-only for a moment, which keeps a writer out (redb), so a resubmitted task that
/// starts in that moment waits a little instead of failing as busy.
fn open_for_writing(out: &Path) -> Result<Store, StoreError> {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        match Store::open(out, Access::Write) {
            Err(StoreError::Busy { .. }) if std::time::Instant::now() < deadline => {
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            r => return r,
        }
    }
}

/// What merging several shards did.
#[derive(Debug, Default)]
pub struct MergeAllReport {
    /// Per shard file, in the order given.
    pub shards: Vec<(PathBuf, MergeReport)>,
    /// The index refreshed once all shards were in, when anything changed.
    pub index: Option<RefreshReport>,
}

/// Why merging shards failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MergeAllError {
    #[error(transparent)]
    Merge(#[from] MergeError),
    #[error(transparent)]
    Index(#[from] IndexStageError),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// The checks of [`merge_all`] before anything is merged.
fn check_shard_set(
    target: &Store,
    paths: &[PathBuf],
    allow_missing: bool,
) -> Result<(), MergeError> {
    let ours = target.read()?.meta_str(BUILD_PARAMS_KEY)?;
    // (path, share, stages) of the built shard files; (path, share, why) of the others.
    let mut built: Vec<(String, Shard, Vec<String>)> = Vec::new();
    let mut unfinished: Vec<(String, Option<Shard>, String)> = Vec::new();
    let mut first_params: Option<(String, String)> = None;
    for path in paths {
        let name = path.display().to_string();
        let store = Store::open(path, Access::Read)?;
        let r = store.read()?;
        if r.meta_str(SHARD_KEY)?.is_none() && r.object_count()? > 0 {
            // A whole database rather than a shard: `merge` checks its parameters.
            continue;
        }
        let share = r.meta_str(SHARD_KEY)?.and_then(|s| Shard::parse(&s).ok());
        match completion(&r, None)? {
            Completion::Built { params, stages } => {
                let Some(share) = share else { continue };
                let other = match (&ours, &first_params) {
                    (Some(o), _) => {
                        Some((format!("the database {}", target.path().display()), o.clone()))
                    }
                    (None, Some((p, o))) => Some((p.clone(), o.clone())),
                    (None, None) => None,
                };
                if let Some((other, theirs)) = other
                    && theirs != params
                {
                    return Err(MergeError::Parameters {
                        path: name,
                        other,
                        theirs: params,
                        ours: theirs,
                    });
                }
                first_params.get_or_insert((name.clone(), params));
                built.push((name, share, stages));
            }
            c => unfinished.push((name, share, c.describe())),
        }
    }
    let all: Vec<(&String, Shard)> = built
        .iter()
        .map(|(p, s, _)| (p, *s))
        .chain(unfinished.iter().filter_map(|(p, s, _)| s.map(|s| (p, s))))
        .collect();
    if let Some((p0, s0)) = all.first()
        && let Some((p1, s1)) = all.iter().find(|(_, s)| s.count != s0.count)
    {
        return Err(MergeError::MixedArrays {
            first: p0.to_string(),
            first_share: s0.to_string(),
            other: p1.to_string(),
            other_share: s1.to_string(),
        });
    }
    let count = all.first().map(|(_, s)| s.count);
    if !unfinished.is_empty() {
        let list = unfinished
            .iter()
            .map(|(p, s, why)| match s {
                Some(s) => format!("shard {s} ({p}) is incomplete: {why}"),
                None => format!("{p} is incomplete: {why}"),
            })
            .collect::<Vec<_>>()
            .join("; ");
        let idx: Vec<u32> = unfinished.iter().filter_map(|(_, s, _)| s.map(|s| s.index)).collect();
        return Err(MergeError::Incomplete {
            list,
            indices: index_ranges(&idx),
            count: count.unwrap_or(0),
        });
    }
    if let Some((_, _, first)) = built.first()
        && built.iter().any(|(_, _, st)| st != first)
    {
        let list = built
            .iter()
            .map(|(_, s, st)| format!("shard {s}: {}", st.join(",")))
            .collect::<Vec<_>>()
            .join("; ");
        return Err(MergeError::Stages { list });
    }
    if let Some(n) = count
        && !allow_missing
    {
        let missing: Vec<u32> =
            (0..n).filter(|i| !built.iter().any(|(_, s, _)| s.index == *i)).collect();
        if !missing.is_empty() {
            return Err(MergeError::MissingShards { indices: index_ranges(&missing), count: n });
        }
    }
    Ok(())
}

/// Folds every shard file into `target` (one transaction per shard), then fits the PCA and builds
/// the index once over everything: shards leave them to the merged database, so merging all
/// shards in one call gives exactly the records of a single-machine build.
/// Every shard file must have run its build to the end, all with the same parameters and stages,
/// and (unless `allow_missing`) the files must hold every share of their array; otherwise
/// nothing is merged and the error names the shards to resubmit.
pub fn merge_all(
    target: &Store,
    paths: &[PathBuf],
    allow_missing: bool,
) -> Result<MergeAllReport, MergeAllError> {
    check_shard_set(target, paths, allow_missing)?;
    let mut out = MergeAllReport::default();
    let mut changed = false;
    for path in paths {
        let shard = Store::open(path, Access::Read)?;
        let rep = merge(target, &shard, path)?;
        changed |= rep.added + rep.updated > 0;
        out.shards.push((path.clone(), rep));
    }
    if changed && target.read()?.meta_str(SHARD_KEY)?.is_none() {
        out.index = Some(refresh_store(target, false)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_partition_the_keys() {
        let keys: Vec<String> = (0..1000).map(|i| format!("psb/{i}")).collect();
        let mut counts = [0usize; 4];
        for k in &keys {
            let owners: Vec<u32> =
                (0..4).filter(|&i| Shard { index: i, count: 4 }.contains(k)).collect();
            assert_eq!(owners.len(), 1);
            counts[owners[0] as usize] += 1;
        }
        assert!(counts.iter().all(|&c| c > 200), "{counts:?}");
    }

    #[test]
    fn shards_come_from_flags_or_schedulers() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        assert!(
            Shard::parse("4/4").is_err()
                && Shard::parse("x").is_err()
                && Shard::parse("1/0").is_err()
        );
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(Shard::from_env(slurm, None), Ok(Shard { index: 2, count: 4 }));
        assert_eq!(
            Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "0")]), Some(3)),
            Ok(Shard { index: 0, count: 3 })
        );
        assert_eq!(
            Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "0")]), None),
            Err(ShardError::NoCount)
        );
        assert_eq!(Shard::from_env(env(&[]), None), Err(ShardError::NoEnvironment));
        // A resubmission of ids 1 and 3 of an array of 4 (`sbatch --array=1,3`): with --shards
        // the task id is the shard index; without it the sparse array is refused, not taken for
        // an array of 2.
        let resubmitted = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ]);
        assert_eq!(Shard::from_env(resubmitted, Some(4)), Ok(Shard { index: 3, count: 4 }));
        assert_eq!(
            Shard::from_env(resubmitted, None),
            Err(ShardError::SparseArray { min: 1, max: 3, count: 2 })
        );
        assert_eq!(
            Shard::from_env(resubmitted, Some(3)),
            Err(ShardError::TaskIdTooLarge { id: 3, count: 3 })
        );
    }
}

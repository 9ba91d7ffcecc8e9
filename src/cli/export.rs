//! `dexnet export --format F --out PATH`: grasp tables for other tools, from one consistent
//! snapshot of the dataset or of a named release. Files are written under a temporary name and
//! renamed at the end, so an interrupted export never leaves a truncated file under PATH.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde_json::json;

use crate::export::source::{self, Selection};
use crate::export::{self as ex, ExportOptions};
use crate::store::{Access, Store};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    /// One row per grasp (pandas.read_csv).
    Csv,
    /// Named arrays in one .npz (numpy.load).
    Npz,
    /// One HDF5 file per object in ACRONYM's layout, meshes beside them.
    Acronym,
    /// One N x 17 .npy per object in GraspNet's convention.
    Graspnet,
    /// The preprocessed meshes as OBJ.
    Mesh,
}

impl Format {
    /// The extension of the one file a format writes (the others write a folder).
    fn extension(self) -> Option<&'static str> {
        match self {
            Format::Csv => Some("csv"),
            Format::Npz => Some("npz"),
            _ => None,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Npz => "npz",
            Format::Acronym => "acronym",
            Format::Graspnet => "graspnet",
            Format::Mesh => "mesh",
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to write (csv and npz write one file; the others a folder of files).
    #[arg(long, value_enum)]
    format: Format,
    /// Output file (csv, npz) or folder (acronym, graspnet, mesh).
    #[arg(long)]
    out: PathBuf,
    /// Export a named release instead of the current dataset.
    #[arg(long)]
    release: Option<String>,
    /// Only objects whose key matches this glob, e.g. 'psb/*'.
    #[arg(long, value_name = "PATTERN")]
    objects: Option<String>,
    /// Only grasps with P_F at least this.
    #[arg(long, value_name = "X")]
    min_pf: Option<f64>,
    /// Include SDF grids (npz).
    #[arg(long)]
    sdf: bool,
    /// P_F at or above which ACRONYM's object_in_gripper label is 1.
    #[arg(long, default_value_t = ex::DEFAULT_PF_THRESHOLD)]
    pf_threshold: f64,
    /// Replace an existing output.
    #[arg(long)]
    force: bool,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

/// Refuses an output name that says another format than the one asked for.
fn check_out_name(format: Format, out: &Path) -> anyhow::Result<()> {
    let ext = out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let known = ["csv", "npz", "h5", "hdf5", "npy", "obj"];
    match (format.extension(), ext.as_deref()) {
        (Some(want), Some(got)) if got != want => bail!(
            "--out {} ends in .{got}, but --format {} writes a .{want} file: name it {} or choose the format its name says",
            out.display(),
            format.name(),
            out.with_extension(want).display()
        ),
        (None, Some(got)) if known.contains(&got) => bail!(
            "--out {} ends in .{got}, but --format {} writes a folder: give a folder name",
            out.display(),
            format.name()
        ),
        _ => Ok(()),
    }
}

pub fn run(db: &Path, args: &Args) -> anyhow::Result<i32> {
    check_out_name(args.format, &args.out)?;
    if args.out.exists() && !args.force {
        bail!("{} already exists; pass --force to replace it", args.out.display());
    }
    if let Some(x) = args.min_pf
        && !(0.0..=1.0).contains(&x)
    {
        bail!("--min-pf must be between 0 and 1, not {x}");
    }
    let store = Store::open(db, Access::Read)?;
    // csv and npz stream: each object is read, written and dropped in turn, so memory holds one
    // object's records (and grid) plus npz's per-grasp tables, not the dataset. The folder
    // formats take every object at once.
    let streams = matches!(args.format, Format::Csv | Format::Npz);
    let sel = Selection {
        release: args.release.clone(),
        pattern: args.objects.clone(),
        min_pf: args.min_pf,
        with_sdf: args.sdf,
        skip_mesh: streams,
    };
    let objects = if streams {
        Vec::new()
    } else {
        let r = store.read()?;
        source::load(&r, &sel)?
    };
    let (mut n_objects, mut grasps) =
        (objects.len(), objects.iter().map(|o| o.grasps.len()).sum::<usize>());
    if !streams && let Some(e) = nothing_to_export(&store, db, args, n_objects, grasps)? {
        return Err(e);
    }
    let opts = ExportOptions { pf_threshold: args.pf_threshold, ..ExportOptions::default() };
    let name = args
        .out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "export".into());
    let tmp = args.out.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let _ = std::fs::remove_file(&tmp);
    let result = (|| -> anyhow::Result<()> {
        match args.format {
            Format::Csv | Format::Npz => {
                let f = std::fs::File::create(&tmp)
                    .with_context(|| format!("cannot create {}", tmp.display()))?;
                let mut w = BufWriter::new(f);
                let r = store.read()?;
                let mut count = |o: &ex::ExportObject| {
                    n_objects += 1;
                    grasps += o.grasps.len();
                };
                if args.format == Format::Csv {
                    let mut csv = ex::csv::CsvWriter::new(&mut w)?;
                    source::for_each(&r, &sel, |o| {
                        count(&o);
                        csv.write_object(&o).map_err(anyhow::Error::from)
                    })?;
                    csv.finish()?;
                } else {
                    let mut npz = ex::npz::NpzWriter::new(&mut w);
                    source::for_each(&r, &sel, |o| {
                        count(&o);
                        npz.add(&o).map_err(anyhow::Error::from)
                    })?;
                    npz.finish()?;
                }
                w.flush()?;
                w.get_ref().sync_all()?;
            }
            Format::Acronym => ex::acronym::write_acronym_dir(&objects, &opts, &tmp)?,
            Format::Graspnet => ex::graspnet::write_graspnet_dir(&objects, &opts, &tmp)?,
            Format::Mesh => ex::obj::write_mesh_dir(&objects, &tmp)?,
        }
        Ok(())
    })();
    // A stream learns only at its end that there was nothing to write.
    if result.is_ok()
        && streams
        && let Some(e) = nothing_to_export(&store, db, args, n_objects, grasps)?
    {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Err(e) = result {
        let _ = std::fs::remove_dir_all(&tmp);
        let _ = std::fs::remove_file(&tmp);
        // A stream reads as it writes: what reading found (no such release, a damaged record)
        // is said as the reading said it, not as a failure to write.
        if e.downcast_ref::<source::SourceError>().is_some() {
            return Err(e);
        }
        if super::is_disk_full(&e) {
            let folder = match args.out.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            bail!(
                "the disk holding {} is full; nothing was written to {}: free some space, then run the same command again",
                folder.display(),
                args.out.display()
            );
        }
        return Err(e.context(format!("cannot write {}", args.out.display())));
    }
    // A file is replaced by the rename itself, so an old export stays whole until the new one
    // takes its name; a folder has to go first.
    if args.out.is_dir() {
        std::fs::remove_dir_all(&args.out)?;
    }
    std::fs::rename(&tmp, &args.out)
        .with_context(|| format!("cannot move the export into {}", args.out.display()))?;
    if args.json {
        super::output::json(
            &json!({"out": args.out.display().to_string(), "objects": n_objects, "grasps": grasps}),
        )?;
    } else {
        super::output::lines(&format!(
            "wrote {n_objects} objects, {grasps} grasps to {}\n",
            args.out.display()
        ))?;
    }
    Ok(0)
}

/// Why an export of `n_objects` objects with `grasps` grasps writes nothing, if it does not.
fn nothing_to_export(
    store: &Store,
    db: &Path,
    args: &Args,
    n_objects: usize,
    grasps: usize,
) -> anyhow::Result<Option<anyhow::Error>> {
    if n_objects == 0 {
        let all = store.read()?.objects()?;
        let hint = match &args.objects {
            Some(p) => crate::keys::suggestion(p, all.iter().map(|o| o.key.as_str())),
            None => String::new(),
        };
        return Ok(Some(anyhow::anyhow!(
            "nothing to export: {}{hint}; nothing was written",
            match (&args.objects, &args.release) {
                (Some(p), _) => format!("no object matches --objects {p:?}"),
                (None, Some(r)) => format!("release {r} holds no object"),
                (None, None) => format!("{} holds no object; `dexnet import` some", db.display()),
            }
        )));
    }
    if grasps == 0 && args.format != Format::Mesh {
        return Ok(Some(anyhow::anyhow!(
            "nothing to export: {}; nothing was written",
            if let Some(x) = args.min_pf {
                format!("no grasp of the {n_objects} objects has P_F at least {x}")
            } else {
                format!("none of the {n_objects} objects has grasps yet: run `dexnet build` first")
            }
        )));
    }
    Ok(None)
}

//! `dexnet sdf MESH --out FILE`: the signed distance grid of any mesh file, no database needed,
//! as `.npz` (`sdf` float32 `[i][j][k]` for x, y, z, `origin`, `voxel_size`), `.npy` (the grid,
//! with origin and voxel size in a `.json` beside it) or SDFGen's text `.sdf`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde_json::json;

use crate::mesh::import::{self, Format};
use crate::mesh::preprocess;
use crate::sdf::{self, SdfParams};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A mesh file (OBJ, OFF, PLY, STL).
    mesh: PathBuf,
    /// Cells per axis.
    #[arg(long, default_value_t = SdfParams::default().dim)]
    dim: u32,
    /// Cells of padding on each side of the longest axis.
    #[arg(long, default_value_t = SdfParams::default().padding)]
    padding: u32,
    /// Output file: `.npz` (grid, origin and voxel size), `.npy` (grid; the frame goes in a
    /// `.json` beside it) or `.sdf` (SDFGen's text format).
    #[arg(long)]
    out: PathBuf,
    /// Bring the mesh into dexnet's canonical frame first (as `import` does).
    #[arg(long)]
    preprocess: bool,
    /// With --preprocess: the mesh is a metric scan, keep its scale.
    #[arg(long)]
    scanned: bool,
    /// Overwrite an existing output file.
    #[arg(long)]
    force: bool,
    /// Print one JSON document.
    #[arg(long)]
    json: bool,
}

pub fn run(_db: &Path, args: &Args) -> anyhow::Result<i32> {
    let format = Format::from_path(&args.mesh).with_context(|| {
        format!(
            "{} is not a mesh file (expected .obj, .off, .ply, .stl or .wrl)",
            args.mesh.display()
        )
    })?;
    let kind =
        match args.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref()
        {
            Some("npy") => "npy",
            Some("npz") => "npz",
            Some("sdf") => "sdf",
            _ => bail!("--out {} must end in .npz, .npy or .sdf", args.out.display()),
        };
    if args.out.exists() && !args.force {
        bail!("{} already exists; pass --force to overwrite it", args.out.display());
    }
    let bytes = std::fs::read(&args.mesh)
        .with_context(|| format!("cannot read {}", args.mesh.display()))?;
    let mut mesh = import::parse(&bytes, format)
        .with_context(|| format!("cannot parse {}", args.mesh.display()))?;
    if args.preprocess {
        mesh = preprocess::canonicalize(&mesh, args.scanned)
            .with_context(|| format!("cannot preprocess {}", args.mesh.display()))?
            .mesh;
    }
    let start = std::time::Instant::now();
    let grid = sdf::compute(&mesh, &SdfParams { dim: args.dim, padding: args.padding })
        .with_context(|| format!("cannot compute the SDF of {}", args.mesh.display()))?;
    let seconds = start.elapsed().as_secs_f64();
    // Write beside the target and rename, so an interrupted run never leaves a truncated file.
    let tmp = args.out.with_extension(format!("{kind}.partial"));
    let written = match kind {
        "npy" => sdf::io::write_npy_path(&grid, &tmp),
        "npz" => write_npz(&grid, &tmp),
        _ => sdf::io::write_sdf_path(&grid, &tmp),
    };
    // On any failure below, the partial file goes too: nothing is left under either name.
    let fail = |e: anyhow::Error| {
        let _ = std::fs::remove_file(&tmp);
        e
    };
    written.with_context(|| format!("cannot write {}", tmp.display())).map_err(fail)?;
    // A bare .npy has no room for where the grid sits: the frame goes beside it.
    let sidecar = (kind == "npy").then(|| args.out.with_extension("json"));
    if let Some(side) = &sidecar {
        let doc = json!({
            "grid": args.out.file_name().map(|n| n.to_string_lossy().into_owned()),
            "dim": grid.dim,
            "origin": grid.origin,
            "voxel_size": grid.voxel_size,
            "convention": "value [i][j][k] is the signed distance at origin + voxel_size * (i, j, k); negative inside",
        });
        std::fs::write(side, serde_json::to_string_pretty(&doc)? + "\n")
            .with_context(|| format!("cannot write {}", side.display()))
            .map_err(fail)?;
    }
    std::fs::rename(&tmp, &args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))
        .map_err(fail)?;
    if args.json {
        super::output::json(&json!({
            "mesh": args.mesh.display().to_string(),
            "out": args.out.display().to_string(),
            "dim": grid.dim,
            "origin": grid.origin,
            "voxel_size": grid.voxel_size,
            "seconds": seconds,
        }))?;
    } else {
        super::output::lines(&format!(
            "wrote {} ({}^3, origin ({:.6}, {:.6}, {:.6}), voxel {:.4} mm, {:.2} s){}\n",
            args.out.display(),
            grid.dim,
            grid.origin[0],
            grid.origin[1],
            grid.origin[2],
            grid.voxel_size * 1e3,
            seconds,
            sidecar
                .map(|s| format!("; origin and voxel size in {}", s.display()))
                .unwrap_or_default()
        ))?;
    }
    Ok(0)
}

/// The grid as an `.npz`: `sdf` (float32, (d, d, d)), `origin` (float64, (3,)), `voxel_size`
/// (float64 scalar).
fn write_npz(grid: &sdf::SdfGrid, path: &Path) -> std::io::Result<()> {
    use std::io::Write;
    let f = std::fs::File::create(path)?;
    let mut zip = crate::export::npy::ZipWriter::new(std::io::BufWriter::new(f));
    let d = grid.dim as usize;
    zip.add_array("sdf.npy", &[d, d, d], &grid.values)?;
    zip.add_array("origin.npy", &[3], &grid.origin)?;
    zip.add_array("voxel_size.npy", &[], &[grid.voxel_size])?;
    let mut w = zip.finish()?;
    w.flush()
}

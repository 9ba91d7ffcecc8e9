//! Dumps the 50 CNN views of meshes to a `.npy` file, so `tools/train_embedding.py` trains on
//! exactly the images `dexnet` renders (see `src/embed/render.rs` for the conventions).
//!
//! ```text
//! cargo run --release --example embed_views -- LIST OUT.npy [--augment A] [--seed S] [--size N] [--max-angle DEG]
//! ```
//!
//! `LIST` has one mesh per line, `PATH<TAB>SCANNED` with `SCANNED` 0 or 1 (blank lines and `#`
//! comments are skipped). Each mesh is parsed, brought into the canonical frame
//! (`mesh::preprocess::canonicalize`) and rendered `A` times (default 1): copy 0 as it is, copy
//! `a > 0` after a rotation drawn from a ChaCha8 generator seeded with `S + a` (default `S` = 0):
//! one of the four half-turns that keep the principal axes (identity, or pi about x, y or z; the
//! sign ambiguities of the canonical frame), composed with a turn about a uniformly random axis
//! by an angle uniform in `[0, DEG]` (default 20 degrees). `OUT.npy` is `uint8` of shape
//! `[meshes, A, 50, N, N]`, each pixel `round(255 * intensity)`. Any mesh that fails to parse
//! or preprocess stops the run with its path.

use std::io::Write;
use std::path::PathBuf;

use dexnet::embed::render::{NUM_VIEWS, ViewParams, render_views};
use dexnet::math::{Point3, Real, UnitQuaternion, Vector3};
use dexnet::mesh::TriMesh;
use dexnet::mesh::import::{Format, parse};
use dexnet::mesh::preprocess::canonicalize;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

struct Args {
    list: PathBuf,
    out: PathBuf,
    augment: usize,
    seed: u64,
    size: usize,
    max_angle: Real,
}

fn parse_args() -> Result<Args, String> {
    let mut pos = Vec::new();
    let mut args = Args {
        list: PathBuf::new(),
        out: PathBuf::new(),
        augment: 1,
        seed: 0,
        size: 32,
        max_angle: 20.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--augment" => {
                args.augment = value("--augment")?.parse().map_err(|e| format!("--augment: {e}"))?
            }
            "--seed" => args.seed = value("--seed")?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--size" => args.size = value("--size")?.parse().map_err(|e| format!("--size: {e}"))?,
            "--max-angle" => {
                args.max_angle =
                    value("--max-angle")?.parse().map_err(|e| format!("--max-angle: {e}"))?
            }
            _ if a.starts_with("--") => return Err(format!("unknown option {a}")),
            _ => pos.push(PathBuf::from(a)),
        }
    }
    let [list, out] = <[PathBuf; 2]>::try_from(pos).map_err(|_| {
        "usage: embed_views LIST OUT.npy [--augment A] [--seed S] [--size N] [--max-angle DEG]"
            .to_string()
    })?;
    if args.augment == 0 || args.size == 0 {
        return Err("--augment and --size must be positive".into());
    }
    args.list = list;
    args.out = out;
    Ok(args)
}

/// The rotation of copy `a` (identity for copy 0), as the module docs describe.
pub fn augmentation(seed: u64, a: usize, max_angle_deg: Real) -> UnitQuaternion {
    if a == 0 {
        return UnitQuaternion::identity();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(a as u64));
    let flip = match rng.random_range(0..4u32) {
        0 => UnitQuaternion::identity(),
        k => UnitQuaternion::from_axis_angle(
            &Vector3::ith_axis(k as usize - 1),
            std::f64::consts::PI,
        ),
    };
    // A uniform direction from three normals would need rand_distr; rejection in the cube is
    // as uniform.
    let axis = loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            break nalgebra::Unit::new_normalize(v);
        }
    };
    let angle = rng.random_range(0.0..=max_angle_deg.max(0.0)).to_radians();
    UnitQuaternion::from_axis_angle(&axis, angle) * flip
}

fn load(path: &PathBuf, scanned: bool) -> Result<TriMesh, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let format = Format::from_path(path)
        .ok_or_else(|| format!("{}: unknown mesh format", path.display()))?;
    let mesh = parse(&bytes, format).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(canonicalize(&mesh, scanned).map_err(|e| format!("{}: {e}", path.display()))?.mesh)
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let text =
        std::fs::read_to_string(&args.list).map_err(|e| format!("{}: {e}", args.list.display()))?;
    let entries: Vec<(PathBuf, bool)> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (p, s) = l.split_once('\t').unwrap_or((l, "0"));
            (PathBuf::from(p), s.trim() == "1")
        })
        .collect();
    let params = ViewParams { size: args.size, ..ViewParams::default() };
    let per_mesh = args.augment * NUM_VIEWS * args.size * args.size;
    let images: Vec<Vec<u8>> = entries
        .par_iter()
        .map(|(path, scanned)| -> Result<Vec<u8>, String> {
            let mesh = load(path, *scanned)?;
            let mut out = Vec::with_capacity(per_mesh);
            for a in 0..args.augment {
                let q = augmentation(args.seed, a, args.max_angle);
                let moved = TriMesh::new(
                    mesh.vertices.iter().map(|p| Point3::from(q * p.coords)).collect(),
                    mesh.faces.clone(),
                );
                let views = render_views(&moved, &params);
                out.extend(views.pixels.iter().map(|&x| (x * 255.0).round() as u8));
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let shape = format!(
        "({}, {}, {}, {}, {})",
        entries.len(),
        args.augment,
        NUM_VIEWS,
        args.size,
        args.size
    );
    write_npy_u8(&args.out, &shape, &images).map_err(|e| format!("{}: {e}", args.out.display()))
}

/// Writes a version 1.0 `.npy` file of `uint8` in C order.
fn write_npy_u8(path: &PathBuf, shape: &str, chunks: &[Vec<u8>]) -> std::io::Result<()> {
    let mut header = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + length (2) + header + newline is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    for c in chunks {
        f.write_all(c)?;
    }
    f.flush()
}

fn main() {
    if let Err(e) = run() {
        eprintln!("embed_views: {e}");
        std::process::exit(1);
    }
}

//! SDF accuracy on real meshes, per source dataset: every voxel of a 32^3 grid against brute
//! force (exact generalized winding number for the sign, every triangle for the distance).
//! Prints, per dataset, the worst sign agreement beyond one voxel from the surface, and the worst
//! distance errors within three voxels and farther out.
//!
//! ```sh
//! cargo bench --bench sdf_accuracy [-- PER_DATASET]    # meshes per dataset, default 5
//! ```

use std::collections::BTreeMap;

use rayon::prelude::*;

use dexnet::mesh::{import, preprocess};
use dexnet::pipeline::discover::{self, DiscoverOptions, Layout};
use dexnet::sdf::{self, SdfParams, reference};

fn main() {
    let per: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(5);
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    let found = discover::discover(&[root], Layout::Auto, &DiscoverOptions::default());
    let mut by_dataset: BTreeMap<String, Vec<discover::Candidate>> = BTreeMap::new();
    for c in found.candidates {
        by_dataset.entry(c.dataset.clone()).or_default().push(c);
    }
    let params = SdfParams { dim: 32, padding: 5 };
    println!(
        "{:<12} {:>6} {:>12} {:>14} {:>14}",
        "dataset", "meshes", "min sign %", "max near vox", "max far vox"
    );
    for (dataset, cands) in by_dataset {
        let mut worst = (1.0f64, 0.0f64, 0.0f64);
        let mut n = 0;
        for c in cands.iter().take(per) {
            let bytes = std::fs::read(&c.path).unwrap();
            let Ok(mesh) = import::parse(&bytes, import::Format::from_path(&c.path).unwrap())
            else {
                continue;
            };
            let mesh = preprocess::canonicalize(&mesh, c.scanned).unwrap().mesh;
            let grid = sdf::compute(&mesh, &params).unwrap();
            let h = grid.voxel_size;
            let d = grid.dim as usize;
            let stats: Vec<(bool, bool, f64, f64)> = (0..grid.values.len())
                .into_par_iter()
                .map(|v| {
                    let r = reference::signed_distance(
                        &mesh,
                        &grid.point(v / (d * d), (v / d) % d, v % d),
                    );
                    let g = grid.values[v] as f64;
                    let err = (g.abs() - r.abs()).abs() / h;
                    (
                        r.abs() > h,
                        (g > 0.0) == (r > 0.0),
                        if r.abs() <= 3.0 * h { err } else { 0.0 },
                        if r.abs() > 3.0 * h { err } else { 0.0 },
                    )
                })
                .collect();
            let counted = stats.iter().filter(|s| s.0).count().max(1);
            let agree = stats.iter().filter(|s| s.0 && s.1).count() as f64 / counted as f64;
            let near = stats.iter().map(|s| s.2).fold(0.0, f64::max);
            let far = stats.iter().map(|s| s.3).fold(0.0, f64::max);
            worst = (worst.0.min(agree), worst.1.max(near), worst.2.max(far));
            n += 1;
        }
        println!(
            "{:<12} {:>6} {:>12.3} {:>14.5} {:>14.3}",
            dataset,
            n,
            worst.0 * 100.0,
            worst.1,
            worst.2
        );
    }
}

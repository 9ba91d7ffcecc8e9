//! Import's whole path on arbitrary bytes: parse (the first byte picks the format and whether the
//! mesh counts as scanned: bit 3 picks wrl, else bits 0-1 pick obj, off, ply or stl, and bit 2
//! means scanned), bring the mesh into its canonical frame, and compute a tiny SDF of it.
//! Whatever parses must either be refused with an error or give a finite canonical mesh and a
//! finite grid: these are what the store will later be asked to validate.
#![no_main]

use dexnet::mesh::import::{Format, parse};
use dexnet::mesh::preprocess::canonicalize;
use dexnet::sdf::{SdfParams, compute};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, bytes)) = data.split_first() else { return };
    // Bit 3 came with the wrl parser; seeds from before it keep their format.
    let format = if sel & 8 != 0 {
        Format::Wrl
    } else {
        [Format::Obj, Format::Off, Format::Ply, Format::Stl][usize::from(sel & 3)]
    };
    let scanned = sel & 4 != 0;
    let Ok(mesh) = parse(bytes, format) else { return };
    let Ok(can) = canonicalize(&mesh, scanned) else { return };
    let finite = |v: &[f64]| v.iter().all(|c| c.is_finite());
    assert!(!can.mesh.faces.is_empty());
    assert!(
        can.mesh.vertices.iter().all(|p| finite(p.coords.as_slice())),
        "non-finite canonical vertex"
    );
    assert!(can.scale.is_finite() && can.scale > 0.0, "scale {}", can.scale);
    assert!(finite(can.obj_from_file.as_slice()), "non-finite transform");
    assert!(can.area.is_finite(), "area {}", can.area);
    assert!(can.volume.is_none_or(f64::is_finite), "volume {:?}", can.volume);
    if can.mesh.faces.len() <= 4096 {
        if let Ok(grid) = compute(&can.mesh, &SdfParams { dim: 12, padding: 2 }) {
            assert!(grid.values.iter().all(|v| v.is_finite()), "non-finite sdf value");
        }
    }
});

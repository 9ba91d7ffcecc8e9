//! Every record type decoded from arbitrary bytes through the validated path the store uses.
//! The first byte picks the record type; the rest is the record's stored bytes. Decoding returns
//! a record or an error; it never panics, reads out of bounds (ASan) or allocates without bound.
//! A decoded grid is also queried, since its values are read in place.
#![no_main]

use dexnet::math::{Point3, Vector3};
use dexnet::records::{self, v1};
use dexnet::store::MAX_MESH_BYTES;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&kind, bytes)) = data.split_first() else { return };
    match kind % 5 {
        0 => {
            let _ = records::from_bytes::<v1::ObjectRecord>(bytes);
        }
        1 => {
            if let Ok(mesh) =
                v1::MeshRecord::decode(bytes, MAX_MESH_BYTES).and_then(v1::MeshRecord::into_mesh)
            {
                let n = mesh.vertices.len();
                assert!(mesh.faces.iter().flatten().all(|&i| (i as usize) < n));
                assert!(mesh.vertices.iter().all(|v| v.coords.iter().all(|c| c.is_finite())));
            }
        }
        2 => {
            let Ok(rec) = v1::ArchivedSdfRecord::access(bytes) else { return };
            let view = rec.view().expect("a validated grid has a view");
            let o = view.origin();
            let h = view.voxel_size();
            let d = f64::from(view.dim());
            for f in [-1.0, 0.0, 0.3, 0.5, d - 1.0, d + 2.0] {
                let p = Point3::new(o[0] + f * h, o[1] + 0.5 * f * h, o[2] - f * h);
                let _ = view.value(&p);
                let _ = view.value_and_gradient(&p);
                let _ = view.find_zero_crossing(&p, &Vector3::new(1.0, 0.5, -0.25), d * h);
            }
        }
        3 => {
            let _ = records::from_bytes::<v1::GraspSetRecord>(bytes);
        }
        _ => {
            let _ = records::from_bytes::<v1::ReleaseRecord>(bytes);
        }
    }
});

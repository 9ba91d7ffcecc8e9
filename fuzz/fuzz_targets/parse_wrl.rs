//! The wrl (VRML 2.0) parser on arbitrary bytes: it returns a mesh that keeps the parser contract
//! (faces, indices in range, finite coordinates) or an error; it never panics, hangs or allocates
//! far beyond the input's size (libFuzzer's malloc limit catches that), nested `USE`s included,
//! which the parser's re-reading budget bounds.
#![no_main]

use dexnet::mesh::import::{Format, parse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = parse(data, Format::Wrl) {
        assert!(!mesh.faces.is_empty(), "a parsed mesh without faces");
        let n = mesh.vertices.len();
        assert!(mesh.faces.iter().flatten().all(|&i| (i as usize) < n), "index out of range");
        assert!(
            mesh.vertices.iter().all(|v| v.coords.iter().all(|c| c.is_finite())),
            "non-finite vertex"
        );
    }
});

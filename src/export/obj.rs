//! `mesh`: the preprocessed meshes as Wavefront OBJ, for simulators and mesh tools.
//!
//! One file per object, `<out>/<key>.obj` (the key's `/`-separated parts become folders). The
//! file opens with `#` comments naming the key and stating that coordinates are metres in
//! dexnet's canonical frame (bounding-box centre at the origin, PCA axes, DESIGN 2.1), with the
//! row-major `obj_from_file` similarity that maps the source file's coordinates into it; then one
//! `v x y z` line per vertex (shortest round-trip decimal floats) and one `f a b c` line per
//! triangle (1-based indices, the stored winding: counter-clockwise seen from outside for
//! closed meshes). No normals, texture coordinates, groups or materials. ACRONYM exports reuse
//! this writer for the mesh their `object/file` names.

use std::io::{self, Write};
use std::path::Path;

use super::{ExportError, ExportObject, key_path, write_file};

/// Writes `object`'s mesh as OBJ to `w`.
pub fn write_obj(object: &ExportObject, w: &mut impl Write) -> io::Result<()> {
    let mesh = &object.mesh;
    let mut buf = Vec::with_capacity(64 + mesh.vertices.len() * 40 + mesh.faces.len() * 20);
    let mut floats = zmij::Buffer::new();
    buf.extend_from_slice(b"# dexnet mesh ");
    buf.extend_from_slice(comment_safe(&object.key).as_bytes());
    buf.extend_from_slice(b"\n# units: metres, in dexnet's canonical frame (bounding-box centre at the origin, PCA axes)\n");
    buf.extend_from_slice(b"# obj_from_file (row-major, p_obj = M p_file):");
    for v in object.obj_from_file {
        buf.push(b' ');
        buf.extend_from_slice(floats.format(v).as_bytes());
    }
    buf.extend_from_slice(
        format!("\n# {} vertices, {} faces\n", mesh.vertices.len(), mesh.faces.len()).as_bytes(),
    );
    for p in &mesh.vertices {
        buf.push(b'v');
        for c in [p.x, p.y, p.z] {
            buf.push(b' ');
            buf.extend_from_slice(floats.format(c).as_bytes());
        }
        buf.push(b'\n');
    }
    for f in &mesh.faces {
        buf.extend_from_slice(format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1).as_bytes());
    }
    w.write_all(&buf)
}

/// Writes `<dir>/<key>.obj` for each object.
pub fn write_mesh_dir<'a>(
    objects: impl IntoIterator<Item = &'a ExportObject>,
    dir: &Path,
) -> Result<(), ExportError> {
    for o in objects {
        let rel = key_path(&o.key, "obj")?;
        let mut bytes = Vec::new();
        write_obj(o, &mut bytes)?;
        write_file(dir, &rel, &bytes)?;
    }
    Ok(())
}

/// The text with line breaks and other control characters escaped, so it stays in its comment.
fn comment_safe(s: &str) -> String {
    s.chars()
        .flat_map(|c| if c.is_control() { c.escape_default().collect::<Vec<_>>() } else { vec![c] })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testdata::{self, bits};

    fn text(o: &ExportObject) -> String {
        let mut out = Vec::new();
        write_obj(o, &mut out).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn layout_and_header() {
        let mut objects = testdata::objects();
        objects[1].key = "ycb/evil\nv 1 2 3".into();
        let t = text(&objects[1]);
        assert!(t.starts_with("# dexnet mesh ycb/evil\\nv 1 2 3\n# units: metres"), "{t}");
        assert_eq!(t.lines().filter(|l| l.starts_with("v ")).count(), 8);
        assert_eq!(t.lines().filter(|l| l.starts_with("f ")).count(), 12);
        assert!(t.contains("\nv -0.02 -0.02 -0.02\n"), "{t}");
        assert!(t.contains("\nf 1 3 2\n"), "{t}");
        assert_eq!(text(&objects[0]), text(&objects[0]));
    }

    #[test]
    fn trimesh_reads_the_exact_vertices() {
        let objects = testdata::objects();
        let dir = tempfile::tempdir().unwrap();
        write_mesh_dir(&objects, dir.path()).unwrap();
        assert!(dir.path().join("flat/empty.obj").is_file());
        let Some(doc) = testdata::check_exports(&["--mesh".as_ref(), dir.path().as_os_str()])
        else {
            return;
        };
        for o in &objects {
            let m = &doc["mesh"][dir.path().to_str().unwrap()]
                [crate::export::slash_path(&key_path(&o.key, "obj").unwrap())];
            let v: Vec<f64> = m["vertices"].as_array().unwrap().iter().map(bits).collect();
            let want: Vec<f64> = o.mesh.vertices.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
            assert_eq!(v, want, "{}", o.key);
            let f: Vec<u64> =
                m["faces"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
            let want: Vec<u64> = o.mesh.faces.iter().flat_map(|f| f.map(u64::from)).collect();
            assert_eq!(f, want);
            if m["reader"] == "trimesh" {
                assert_eq!(m["is_watertight"], true);
            }
        }
    }
}

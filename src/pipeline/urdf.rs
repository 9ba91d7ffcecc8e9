//! URDF object descriptions (`import --layout urdf`, and URDF rows of a manifest): the meshes a
//! URDF's visual geometry names (its collision geometry when it has no visual mesh), each with
//! its `scale` and `<origin xyz rpy>`, read into one rigid mesh at the size it is simulated at.
//! pybullet's objects, robosuite's and many YCB sets ship this way. Joints are not followed: every
//! link's meshes are placed by their own origin only, which is exact for the single-link object
//! files these sets use.

use std::path::{Path, PathBuf};

use crate::math::{Point3, Vector3};
use crate::mesh::TriMesh;
use crate::mesh::import::{self, Format};

/// Files larger than this are refused before reading them (a URDF is a few kilobytes).
pub const MAX_URDF_BYTES: u64 = 16 << 20;

/// One mesh a URDF places.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    pub mesh: PathBuf,
    pub scale: [f64; 3],
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
}

/// Reads the mesh parts of the URDF text `text` found at `path` (mesh file names are resolved
/// against its folder; `package://NAME/` and `file://` prefixes are dropped).
pub fn parts(path: &Path, text: &str) -> Result<Vec<Part>, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("not a URDF: {e}"))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(format!(
            "not a URDF: the root element is <{}>, not <robot>",
            robot.tag_name().name()
        ));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut found = Vec::new();
    for kind in ["visual", "collision"] {
        for link in robot.children().filter(|n| n.has_tag_name("link")) {
            for v in link.children().filter(|n| n.has_tag_name(kind)) {
                let Some(mesh) = v
                    .children()
                    .find(|n| n.has_tag_name("geometry"))
                    .and_then(|g| g.children().find(|n| n.has_tag_name("mesh")))
                else {
                    continue;
                };
                let name = mesh.attribute("filename").ok_or("a <mesh> has no filename")?;
                let scale = match mesh.attribute("scale") {
                    Some(s) => triple(s, "scale")?,
                    None => [1.0; 3],
                };
                if scale.contains(&0.0) {
                    return Err(format!("mesh {name} has a zero scale"));
                }
                let origin = v.children().find(|n| n.has_tag_name("origin"));
                let xyz = match origin.and_then(|o| o.attribute("xyz")) {
                    Some(s) => triple(s, "origin xyz")?,
                    None => [0.0; 3],
                };
                let rpy = match origin.and_then(|o| o.attribute("rpy")) {
                    Some(s) => triple(s, "origin rpy")?,
                    None => [0.0; 3],
                };
                found.push(Part { mesh: resolve(dir, name), scale, xyz, rpy });
            }
        }
        if !found.is_empty() {
            return Ok(found);
        }
    }
    Err("the URDF names no mesh in its visual or collision geometry".into())
}

fn triple(s: &str, what: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|t| t.parse::<f64>().map_err(|_| format!("{what} {s:?} is not three numbers")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([*a, *b, *c]),
        [a] if a.is_finite() && what == "scale" => Ok([*a; 3]),
        _ => Err(format!("{what} {s:?} is not three finite numbers")),
    }
}

fn resolve(dir: &Path, name: &str) -> PathBuf {
    let rest = if let Some(r) = name.strip_prefix("package://") {
        // package://NAME/rel: the package is the URDF's own folder tree, as in these sets.
        r.split_once('/').map_or(r, |(_, rel)| rel)
    } else {
        name.strip_prefix("file://").unwrap_or(name)
    };
    let p = Path::new(rest);
    if p.is_absolute() { p.to_path_buf() } else { dir.join(p) }
}

/// One URDF read whole: its mesh, placed and scaled, and every byte it was made from (the URDF
/// and its mesh files, for the content hash).
pub struct Loaded {
    pub mesh: TriMesh,
    pub bytes: Vec<u8>,
    pub formats: Vec<Format>,
}

/// Reads the URDF at `path` and every mesh it names, merged into one mesh.
pub fn load(path: &Path, max_mesh_bytes: u64) -> Result<Loaded, String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read it: {e}"))?;
    if meta.len() > MAX_URDF_BYTES {
        return Err(format!("the URDF is larger than {} MiB", MAX_URDF_BYTES >> 20));
    }
    let urdf = std::fs::read(path).map_err(|e| format!("cannot read it: {e}"))?;
    let text = std::str::from_utf8(&urdf).map_err(|_| "the URDF is not UTF-8 text".to_string())?;
    let mut bytes = urdf.clone();
    let (mut vertices, mut faces, mut formats) = (Vec::new(), Vec::new(), Vec::new());
    for part in parts(path, text)? {
        let shown = part.mesh.display();
        let format = Format::from_path(&part.mesh)
            .ok_or_else(|| format!("its mesh {shown} is not a mesh file this version reads"))?;
        let size = std::fs::metadata(&part.mesh)
            .map_err(|e| format!("its mesh {shown} cannot be read: {e}"))?
            .len();
        if size > max_mesh_bytes {
            return Err(format!("its mesh {shown} is larger than {} GiB", max_mesh_bytes >> 30));
        }
        let data = std::fs::read(&part.mesh)
            .map_err(|e| format!("its mesh {shown} cannot be read: {e}"))?;
        let m = import::parse(&data, format).map_err(|e| format!("its mesh {shown}: {e}"))?;
        bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&data);
        let rot = nalgebra::Rotation3::from_euler_angles(part.rpy[0], part.rpy[1], part.rpy[2]);
        let base = vertices.len() as u32;
        let flip = part.scale.iter().product::<f64>() < 0.0;
        vertices.extend(m.vertices.iter().map(|p| {
            let s = Vector3::new(p.x * part.scale[0], p.y * part.scale[1], p.z * part.scale[2]);
            Point3::from(rot * s + Vector3::from(part.xyz))
        }));
        // A mirroring scale reverses the winding; keep faces outward.
        faces.extend(m.faces.iter().map(|f| {
            let f = f.map(|i| i + base);
            if flip { [f[0], f[2], f[1]] } else { f }
        }));
        formats.push(format);
    }
    Ok(Loaded { mesh: TriMesh::new(vertices, faces), bytes, formats })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::mesh::import::tests::CUBE_OBJ;

    fn urdf(mesh: &str, extra: &str) -> String {
        format!(
            r#"<robot name="thing"><link name="base">
              <visual><origin xyz="1 2 3" rpy="0 0 1.5707963267948966"/>
                <geometry><mesh filename="{mesh}" scale="0.5 0.5 2"/></geometry></visual>
              <collision><geometry><box size="1 1 1"/></geometry></collision>{extra}
            </link></robot>"#
        )
    }

    #[test]
    fn a_visual_mesh_is_placed_and_scaled() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("cube.obj"), CUBE_OBJ).unwrap();
        let p = dir.path().join("thing.urdf");
        std::fs::write(&p, urdf("package://thing/cube.obj", "")).unwrap();
        let l = load(&p, 1 << 30).unwrap();
        // Volume 0.5 * 0.5 * 2 = 0.5; the box spans x in [0.5, 1] after a quarter turn about z
        // (y was 0..0.5 -> x in -0.5..0, moved by 1), y in [2, 2.5], z in [3, 5].
        assert!((l.mesh.signed_volume() - 0.5).abs() < 1e-9, "{}", l.mesh.signed_volume());
        let b = l.mesh.aabb().unwrap();
        for (got, want) in [
            (b.min.x, 0.5),
            (b.max.x, 1.0),
            (b.min.y, 2.0),
            (b.max.y, 2.5),
            (b.min.z, 3.0),
            (b.max.z, 5.0),
        ] {
            assert!((got - want).abs() < 1e-9, "{b:?}");
        }
        // The hash covers the URDF and the mesh bytes.
        assert!(l.bytes.len() > CUBE_OBJ.len());
    }

    #[test]
    fn collision_meshes_stand_in_and_mirrors_keep_faces_outward() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("c.obj"), CUBE_OBJ).unwrap();
        let p = dir.path().join("m.urdf");
        std::fs::write(
            &p,
            r#"<robot name="m"><link name="l"><collision><geometry>
               <mesh filename="c.obj" scale="-1 1 1"/></geometry></collision></link></robot>"#,
        )
        .unwrap();
        let l = load(&p, 1 << 30).unwrap();
        assert!((l.mesh.signed_volume() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn broken_urdfs_say_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.urdf");
        for (text, want) in [
            ("<robot", "not a URDF"),
            ("<scene/>", "not <robot>"),
            ("<robot name='a'><link name='l'/></robot>", "names no mesh"),
            (&urdf("missing.obj", "") as &str, "missing.obj cannot be read"),
            (&urdf("c.obj\" scale=\"1 x", ""), "not a URDF"),
        ] {
            std::fs::write(&p, text).unwrap();
            let err = load(&p, 1 << 30).err().unwrap_or_default();
            assert!(err.contains(want), "{text}: {err}");
        }
        std::fs::write(
            &p,
            r#"<robot name="a"><link name="l"><visual><geometry><mesh filename="c.obj" scale="1 0 1"/></geometry></visual></link></robot>"#,
        )
        .unwrap();
        assert!(load(&p, 1 << 30).err().unwrap().contains("zero scale"));
    }
}

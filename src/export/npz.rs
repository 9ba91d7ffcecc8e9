//! `npz`: the whole export as named arrays in one `.npz`, for `numpy.load`.
//!
//! With M objects and N grasps (all objects' grasps, in export order) the archive holds:
//! `keys`, `datasets`, `categories` (M, unicode `<U..`; a missing category is `""`),
//! `scale` (M, float64, the uniform scale inside `obj_from_file`), `obj_from_file` (M, 4, 4,
//! float64, row-major, `p_obj = M p_file`), `object_index` (N, int64, the grasp's row in `keys`),
//! `grasp_id` (N, int64), `center`, `axis` (N, 3, float64), `width` (N, float64),
//! `contacts`, `normals` (N, 2, 3, float64), `pf` (N, float64, NaN when not evaluated),
//! `successes`, `samples` (N, int64, -1 when not evaluated), `epsilon` (N, float64, NaN when
//! missing), and from the approach stage for the database's gripper: `approach` (N, 3, float64,
//! the best collision-free approach direction, unit, from the hand toward the object; NaN rows
//! when no approach is free), `collision_free` (N, bool, some approach is free),
//! `free_approaches` (N, int64, how many of the searched angles are free) and `fits` (N, bool,
//! the grasp's width is within the gripper's opening); grasps of an object without current
//! approaches have NaN, false, 0 and false, so the arrays cover every grasp; an export in which no
//! object has approaches (a release, or a database built without the stage) has none of the four. Frames and conventions are the csv's: canonical object frame, metres, `axis` the
//! unit closing axis along which jaw 1 closes onto `contacts[:, 0]`, normals unit and pointing
//! into the object. When any object has an SDF grid: `sdf_<i>` (float32, (d, d, d), indexed
//! `[i][j][k]` with k fastest, the value at `sdf_origin[i] + voxel_size * (i, j, k)`) for each
//! object `i` that has one, plus `sdf_origin` (M, 3) and `sdf_voxel_size` (M), NaN for objects
//! without a grid. When any object has an embedding: `embeddings` (M, D, float32), NaN rows for
//! objects without one. Entries are stored uncompressed in a fixed order (each `sdf_<i>` as its
//! object is added, then the tables above in the order listed) with a fixed 1980-01-01
//! timestamp, so the same data always gives the same file.

use std::io::Write;

use super::npy::{self, ZipWriter};
use super::{ExportError, ExportObject};

/// Streams an `.npz`: grids are written as objects arrive; the per-grasp and per-object tables
/// are gathered and written by [`NpzWriter::finish`].
pub struct NpzWriter<W: Write> {
    zip: ZipWriter<W>,
    keys: Vec<String>,
    datasets: Vec<String>,
    categories: Vec<String>,
    scale: Vec<f64>,
    obj_from_file: Vec<f64>,
    object_index: Vec<i64>,
    grasp_id: Vec<i64>,
    center: Vec<f64>,
    axis: Vec<f64>,
    width: Vec<f64>,
    contacts: Vec<f64>,
    normals: Vec<f64>,
    pf: Vec<f64>,
    successes: Vec<i64>,
    samples: Vec<i64>,
    epsilon: Vec<f64>,
    approach: Vec<f64>,
    collision_free: Vec<bool>,
    free_approaches: Vec<i64>,
    fits: Vec<bool>,
    any_sdf: bool,
    /// Some grasp has current approaches: only then are the approach arrays written, so that
    /// exports without them (every release) keep the bytes they had before the approach stage.
    any_approach: bool,
    sdf_origin: Vec<f64>,
    sdf_voxel_size: Vec<f64>,
    embedding_dim: Option<usize>,
    /// One entry per object: its embedding's values, empty when it has none.
    embeddings: Vec<Vec<f32>>,
}

impl<W: Write> NpzWriter<W> {
    pub fn new(w: W) -> Self {
        NpzWriter {
            zip: ZipWriter::new(w),
            keys: Vec::new(),
            datasets: Vec::new(),
            categories: Vec::new(),
            scale: Vec::new(),
            obj_from_file: Vec::new(),
            object_index: Vec::new(),
            grasp_id: Vec::new(),
            center: Vec::new(),
            axis: Vec::new(),
            width: Vec::new(),
            contacts: Vec::new(),
            normals: Vec::new(),
            pf: Vec::new(),
            successes: Vec::new(),
            samples: Vec::new(),
            epsilon: Vec::new(),
            approach: Vec::new(),
            collision_free: Vec::new(),
            free_approaches: Vec::new(),
            fits: Vec::new(),
            any_sdf: false,
            any_approach: false,
            sdf_origin: Vec::new(),
            sdf_voxel_size: Vec::new(),
            embedding_dim: None,
            embeddings: Vec::new(),
        }
    }

    /// Reserves room for `objects` more objects and `grasps` more grasps, sparing the column
    /// tables their regrowth when the caller knows the totals.
    pub fn reserve(&mut self, objects: usize, grasps: usize) {
        for v in [&mut self.scale, &mut self.sdf_voxel_size] {
            v.reserve(objects);
        }
        self.obj_from_file.reserve(16 * objects);
        self.sdf_origin.reserve(3 * objects);
        for v in
            [&mut self.object_index, &mut self.grasp_id, &mut self.successes, &mut self.samples]
        {
            v.reserve(grasps);
        }
        for v in [&mut self.width, &mut self.pf, &mut self.epsilon] {
            v.reserve(grasps);
        }
        for v in [&mut self.center, &mut self.axis, &mut self.approach] {
            v.reserve(3 * grasps);
        }
        for v in [&mut self.contacts, &mut self.normals] {
            v.reserve(6 * grasps);
        }
    }

    /// Adds one object: its grid (if any) goes into the archive now, the rest at `finish`.
    pub fn add(&mut self, o: &ExportObject) -> Result<(), ExportError> {
        let i = self.keys.len();
        if let Some(e) = &o.embedding {
            match self.embedding_dim {
                None => self.embedding_dim = Some(e.len()),
                Some(d) if d != e.len() => {
                    return Err(ExportError::EmbeddingDim {
                        key: o.key.clone(),
                        expected: d,
                        found: e.len(),
                    });
                }
                Some(_) => {}
            }
        }
        if let Some(s) = &o.sdf {
            let d = s.dim as usize;
            let expected = d * d * d;
            if s.values.len() != expected {
                return Err(ExportError::SdfSize {
                    key: o.key.clone(),
                    dim: s.dim,
                    expected,
                    found: s.values.len(),
                });
            }
            self.zip.add_array(&format!("sdf_{i}.npy"), &[d, d, d], &s.values)?;
            self.any_sdf = true;
            self.sdf_origin.extend_from_slice(&s.origin);
            self.sdf_voxel_size.push(s.voxel_size);
        } else {
            self.sdf_origin.extend_from_slice(&[f64::NAN; 3]);
            self.sdf_voxel_size.push(f64::NAN);
        }
        self.embeddings.push(o.embedding.clone().unwrap_or_default());
        self.keys.push(o.key.clone());
        self.datasets.push(o.dataset.clone());
        self.categories.push(o.category.clone().unwrap_or_default());
        self.scale.push(o.scale);
        self.obj_from_file.extend_from_slice(&o.obj_from_file);
        self.object_index.extend(std::iter::repeat_n(i as i64, o.grasps.len()));
        for g in &o.grasps {
            self.grasp_id.push(g.id as i64);
            self.center.extend_from_slice(&g.center);
            self.axis.extend_from_slice(&g.axis);
            self.width.push(g.width);
            self.contacts.extend(g.contacts.iter().flatten());
            self.normals.extend(g.normals.iter().flatten());
            self.pf.push(g.pf.unwrap_or(f64::NAN));
            self.successes.push(g.successes.map_or(-1, i64::from));
            self.samples.push(g.samples.map_or(-1, i64::from));
            self.epsilon.push(g.epsilon.unwrap_or(f64::NAN));
            self.any_approach |= g.approach.is_some();
            let (direction, free, fits) = super::csv::approach_columns(g);
            self.approach.extend_from_slice(&direction.unwrap_or([f64::NAN; 3]));
            self.collision_free.push(direction.is_some());
            self.free_approaches.push(i64::from(free));
            self.fits.push(fits);
        }
        Ok(())
    }

    /// Writes the tables and the zip directory, and returns the writer.
    pub fn finish(mut self) -> Result<W, ExportError> {
        let m = self.keys.len();
        let n = self.grasp_id.len();
        let zip = &mut self.zip;
        zip.add("keys.npy", &[&npy::unicode_array(&self.keys)])?;
        zip.add("datasets.npy", &[&npy::unicode_array(&self.datasets)])?;
        zip.add("categories.npy", &[&npy::unicode_array(&self.categories)])?;
        zip.add_array("scale.npy", &[m], &self.scale)?;
        zip.add_array("obj_from_file.npy", &[m, 4, 4], &self.obj_from_file)?;
        zip.add_array("object_index.npy", &[n], &self.object_index)?;
        zip.add_array("grasp_id.npy", &[n], &self.grasp_id)?;
        zip.add_array("center.npy", &[n, 3], &self.center)?;
        zip.add_array("axis.npy", &[n, 3], &self.axis)?;
        zip.add_array("width.npy", &[n], &self.width)?;
        zip.add_array("contacts.npy", &[n, 2, 3], &self.contacts)?;
        zip.add_array("normals.npy", &[n, 2, 3], &self.normals)?;
        zip.add_array("pf.npy", &[n], &self.pf)?;
        zip.add_array("successes.npy", &[n], &self.successes)?;
        zip.add_array("samples.npy", &[n], &self.samples)?;
        zip.add_array("epsilon.npy", &[n], &self.epsilon)?;
        if self.any_approach {
            zip.add_array("approach.npy", &[n, 3], &self.approach)?;
            zip.add_array("collision_free.npy", &[n], &self.collision_free)?;
            zip.add_array("free_approaches.npy", &[n], &self.free_approaches)?;
            zip.add_array("fits.npy", &[n], &self.fits)?;
        }
        if self.any_sdf {
            zip.add_array("sdf_origin.npy", &[m, 3], &self.sdf_origin)?;
            zip.add_array("sdf_voxel_size.npy", &[m], &self.sdf_voxel_size)?;
        }
        if let Some(d) = self.embedding_dim {
            let mut flat = Vec::with_capacity(m * d);
            for e in &self.embeddings {
                if e.is_empty() {
                    flat.extend(std::iter::repeat_n(f32::NAN, d));
                } else {
                    flat.extend_from_slice(e);
                }
            }
            zip.add_array("embeddings.npy", &[m, d], &flat)?;
        }
        Ok(self.zip.finish()?)
    }
}

/// Writes the `.npz` for `objects` to `w`.
pub fn write_npz<'a, W: Write>(
    objects: impl IntoIterator<Item = &'a ExportObject>,
    w: &mut W,
) -> Result<(), ExportError> {
    let objects: Vec<&ExportObject> = objects.into_iter().collect();
    let mut npz = NpzWriter::new(w);
    npz.reserve(objects.len(), objects.iter().map(|o| o.grasps.len()).sum());
    for o in objects {
        npz.add(o)?;
    }
    npz.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testdata::{self, bits};

    fn bytes(objects: &[ExportObject]) -> Vec<u8> {
        let mut out = Vec::new();
        write_npz(objects, &mut out).unwrap();
        out
    }

    #[test]
    fn deterministic() {
        let objects = testdata::objects();
        let a = bytes(&objects);
        assert_eq!(a, bytes(&objects));
        assert!(a.windows(11).any(|w| w == b"sdf_0.npy\x93N"));
        assert!(!a.windows(5).any(|w| w == b"sdf_1"));
    }

    #[test]
    fn refuses_mixed_embedding_dimensions_and_bad_grids() {
        let mut objects = testdata::objects();
        objects[2].embedding = Some(vec![1.0; 4]);
        let err = write_npz(&objects, &mut Vec::new()).unwrap_err();
        assert!(matches!(err, ExportError::EmbeddingDim { expected: 3, found: 4, .. }), "{err}");
        let mut objects = testdata::objects();
        objects[0].sdf.as_mut().unwrap().values.pop();
        assert!(matches!(write_npz(&objects, &mut Vec::new()), Err(ExportError::SdfSize { .. })));
    }

    #[test]
    fn numpy_loads_every_array() {
        let objects = testdata::with_approaches();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.npz");
        std::fs::write(&path, bytes(&objects)).unwrap();
        let Some(doc) = testdata::check_exports(&["--npz".as_ref(), path.as_os_str()]) else {
            return;
        };
        let a = &doc["npz"][path.to_str().unwrap()];
        let shape = |name: &str| {
            a[name]["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as usize)
                .collect::<Vec<_>>()
        };
        let floats =
            |name: &str| a[name]["data"].as_array().unwrap().iter().map(bits).collect::<Vec<f64>>();
        let ints = |name: &str| {
            a[name]["data"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_i64().unwrap())
                .collect::<Vec<i64>>()
        };
        let grasps: Vec<(usize, &crate::export::ExportGrasp)> = objects
            .iter()
            .enumerate()
            .flat_map(|(i, o)| o.grasps.iter().map(move |g| (i, g)))
            .collect();
        let n = grasps.len();
        assert_eq!(a["keys"]["dtype"], "<U10");
        assert_eq!(a["keys"]["data"], serde_json::json!(["psb/12\"9,8", "ycb/box", "flat/empty"]));
        assert_eq!(
            a["categories"]["data"],
            serde_json::json!(["mug, \"big\"\nred", "", "Ünïcode ✓"])
        );
        assert_eq!(a["datasets"]["data"], serde_json::json!(["psb", "ycb", "flat"]));
        for (name, dtype, s) in [
            ("object_index", "int64", vec![n]),
            ("grasp_id", "int64", vec![n]),
            ("center", "float64", vec![n, 3]),
            ("axis", "float64", vec![n, 3]),
            ("width", "float64", vec![n]),
            ("contacts", "float64", vec![n, 2, 3]),
            ("normals", "float64", vec![n, 2, 3]),
            ("pf", "float64", vec![n]),
            ("successes", "int64", vec![n]),
            ("samples", "int64", vec![n]),
            ("epsilon", "float64", vec![n]),
            ("approach", "float64", vec![n, 3]),
            ("collision_free", "bool", vec![n]),
            ("free_approaches", "int64", vec![n]),
            ("fits", "bool", vec![n]),
            ("scale", "float64", vec![3]),
            ("obj_from_file", "float64", vec![3, 4, 4]),
            ("sdf_origin", "float64", vec![3, 3]),
            ("sdf_voxel_size", "float64", vec![3]),
            ("embeddings", "float32", vec![3, 3]),
            ("sdf_0", "float32", vec![3, 3, 3]),
        ] {
            assert_eq!(a[name]["dtype"], dtype, "{name}");
            assert_eq!(shape(name), s, "{name}");
        }
        assert!(a.get("sdf_1").is_none() && a.get("sdf_2").is_none());
        let want_idx: Vec<i64> = grasps.iter().map(|(i, _)| *i as i64).collect();
        assert_eq!(ints("object_index"), want_idx);
        assert_eq!(ints("grasp_id"), grasps.iter().map(|(_, g)| g.id as i64).collect::<Vec<_>>());
        let flat = |f: &dyn Fn(&crate::export::ExportGrasp) -> Vec<f64>| {
            grasps.iter().flat_map(|(_, g)| f(g)).collect::<Vec<f64>>()
        };
        assert_eq!(floats("center"), flat(&|g| g.center.to_vec()));
        assert_eq!(floats("axis"), flat(&|g| g.axis.to_vec()));
        assert_eq!(floats("width"), flat(&|g| vec![g.width]));
        assert_eq!(floats("contacts"), flat(&|g| g.contacts.iter().flatten().copied().collect()));
        assert_eq!(floats("normals"), flat(&|g| g.normals.iter().flatten().copied().collect()));
        let same = |x: &[f64], y: &[f64]| {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| a == b || a.is_nan() && b.is_nan())
        };
        assert!(same(&floats("pf"), &flat(&|g| vec![g.pf.unwrap_or(f64::NAN)])));
        assert!(same(&floats("epsilon"), &flat(&|g| vec![g.epsilon.unwrap_or(f64::NAN)])));
        assert_eq!(
            ints("successes"),
            grasps.iter().map(|(_, g)| g.successes.map_or(-1, i64::from)).collect::<Vec<_>>()
        );
        assert_eq!(
            ints("samples"),
            grasps.iter().map(|(_, g)| g.samples.map_or(-1, i64::from)).collect::<Vec<_>>()
        );
        let columns: Vec<_> =
            grasps.iter().map(|(_, g)| crate::export::csv::approach_columns(g)).collect();
        assert!(same(
            &floats("approach"),
            &columns.iter().flat_map(|c| c.0.unwrap_or([f64::NAN; 3])).collect::<Vec<_>>()
        ));
        let bools = |name: &str| -> Vec<bool> {
            a[name]["data"].as_array().unwrap().iter().map(|v| v.as_bool().unwrap()).collect()
        };
        let want_free: Vec<bool> = columns.iter().map(|c| c.0.is_some()).collect();
        assert_eq!(bools("collision_free"), want_free);
        assert_eq!(want_free, [true, false, true, false]);
        assert_eq!(ints("free_approaches"), columns.iter().map(|c| c.1 as i64).collect::<Vec<_>>());
        assert_eq!(bools("fits"), columns.iter().map(|c| c.2).collect::<Vec<_>>());
        assert_eq!(floats("obj_from_file")[..16], objects[0].obj_from_file);
        let sdf = objects[0].sdf.as_ref().unwrap();
        assert_eq!(floats("sdf_0"), sdf.values.iter().map(|&v| v as f64).collect::<Vec<_>>());
        assert!(same(
            &floats("sdf_origin"),
            &[-0.05, -0.05, -0.05, f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN]
        ));
        assert!(same(
            &floats("embeddings"),
            &[0.5, -1.25, 3.0, f64::NAN, f64::NAN, f64::NAN, 1.0, 2.0, 3.0]
        ));
    }

    #[test]
    fn empty_export_still_loads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.npz");
        std::fs::write(&path, bytes(&[])).unwrap();
        let Some(doc) = testdata::check_exports(&["--npz".as_ref(), path.as_os_str()]) else {
            return;
        };
        let a = &doc["npz"][path.to_str().unwrap()];
        assert_eq!(a["center"]["shape"], serde_json::json!([0, 3]));
        assert_eq!(a["keys"]["dtype"], "<U1");
        assert!(a.get("embeddings").is_none() && a.get("sdf_origin").is_none());
    }
}

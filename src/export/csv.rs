//! `csv`: one row per grasp, for pandas and spreadsheets.
//!
//! Columns, in order: `key, category, grasp_id, center_x, center_y, center_z, axis_x, axis_y,
//! axis_z, width, contact1_x, contact1_y, contact1_z, contact2_x, contact2_y, contact2_z,
//! normal1_x, normal1_y, normal1_z, normal2_x, normal2_y, normal2_z, pf, successes, samples,
//! epsilon, approach_x, approach_y, approach_z, collision_free, free_approaches, fits`. Everything is in the object's canonical frame (bounding-box centre at the origin,
//! PCA axes), in metres; `axis` is the unit closing axis (jaw 1 closes along +axis onto contact 1),
//! `width` the distance between the contacts, normals are unit and point into the object.
//! `contact1`/`normal1` are the grasp's contact 0, `contact2`/`normal2` its contact 1. The last
//! six come from the approach stage for the database's gripper (`build --gripper`): `approach`
//! the best collision-free approach direction (unit, from the hand toward the object; empty when
//! no approach is free), `collision_free` (`true` when some approach is free), `free_approaches`
//! (how many of the searched angles are free) and `fits` (`true` when the grasp's width is within
//! the gripper's opening). An object without current approaches (the stage has not run since its
//! grasps changed, or the export reads a release) has empty approach fields, `false`, `0` and
//! `false`, so every object's rows have the same columns. Floats are
//! printed shortest-round-trip (`0.015`, `1e-7`, always with a `.` or an exponent, so a column of
//! whole numbers still reads as float), so `float(text)` gives back the stored `f64` exactly.
//! A missing value (no category, no quality yet) is an empty field. Text fields that contain a
//! comma, a double quote, CR or LF are quoted, with quotes doubled (RFC 4180); lines end in LF and
//! the file is UTF-8 without a byte-order mark. Rows follow the export's object order, then the
//! object's grasp order. With pandas, `pd.read_csv(path)` gives float64 for every number and
//! int64 for `grasp_id`; `successes` and `samples` are int64 when every row has them and float64
//! (NaN for missing) otherwise, so pass `dtype={"successes": "Int64", "samples": "Int64"}` to keep
//! them integers. pandas 3 reads every float back exactly (checked on 4.2 million random
//! full-precision values); with older pandas pass `float_precision="round_trip"` to be sure of
//! the last bit. An empty category reads as NaN, and a category column with no value at all
//! reads as float64; pass `dtype={"key": str, "category": str}` where that matters.

use std::io::{self, Write};

use super::{ExportGrasp, ExportObject};

/// The header line, without its newline.
pub const HEADER: &str = "key,category,grasp_id,center_x,center_y,center_z,axis_x,axis_y,axis_z,width,\
contact1_x,contact1_y,contact1_z,contact2_x,contact2_y,contact2_z,\
normal1_x,normal1_y,normal1_z,normal2_x,normal2_y,normal2_z,pf,successes,samples,epsilon,\
approach_x,approach_y,approach_z,collision_free,free_approaches,fits";

/// Bytes buffered before each write to the underlying writer.
const CHUNK: usize = 1 << 16;

/// Streams the grasp table: the header on creation, then the rows of each object added.
pub struct CsvWriter<W: Write> {
    w: W,
    buf: Vec<u8>,
    floats: zmij::Buffer,
}

impl<W: Write> CsvWriter<W> {
    /// Starts the table by writing its header.
    pub fn new(w: W) -> io::Result<Self> {
        let mut buf = Vec::with_capacity(CHUNK + 4096);
        buf.extend_from_slice(HEADER.as_bytes());
        buf.push(b'\n');
        Ok(CsvWriter { w, buf, floats: zmij::Buffer::new() })
    }

    /// Appends one row per grasp of `object`.
    pub fn write_object(&mut self, object: &ExportObject) -> io::Result<()> {
        // The key and category prefix is the same on every row of the object: escape it once.
        let mut prefix = Vec::new();
        push_text(&mut prefix, &object.key);
        prefix.push(b',');
        if let Some(c) = &object.category {
            push_text(&mut prefix, c);
        }
        prefix.push(b',');
        for g in &object.grasps {
            self.buf.extend_from_slice(&prefix);
            self.row(g);
            if self.buf.len() >= CHUNK {
                self.w.write_all(&self.buf)?;
                self.buf.clear();
            }
        }
        Ok(())
    }

    fn row(&mut self, g: &ExportGrasp) {
        push_u64(&mut self.buf, g.id as u64);
        let mut f = |buf: &mut Vec<u8>, v: f64| {
            buf.push(b',');
            buf.extend_from_slice(self.floats.format(v).as_bytes());
        };
        for v in g.center.iter().chain(&g.axis).chain([&g.width]) {
            f(&mut self.buf, *v);
        }
        for v in g.contacts.iter().chain(&g.normals).flatten() {
            f(&mut self.buf, *v);
        }
        self.buf.push(b',');
        if let Some(v) = g.pf {
            self.buf.extend_from_slice(self.floats.format(v).as_bytes());
        }
        for n in [g.successes, g.samples] {
            self.buf.push(b',');
            if let Some(n) = n {
                push_u64(&mut self.buf, n as u64);
            }
        }
        self.buf.push(b',');
        if let Some(v) = g.epsilon {
            self.buf.extend_from_slice(self.floats.format(v).as_bytes());
        }
        let (direction, free, fits) = approach_columns(g);
        for v in direction.iter().flatten() {
            self.buf.push(b',');
            self.buf.extend_from_slice(self.floats.format(*v).as_bytes());
        }
        if direction.is_none() {
            self.buf.extend_from_slice(b",,,");
        }
        self.buf.extend_from_slice(if direction.is_some() { b",true," } else { b",false," });
        push_u64(&mut self.buf, free as u64);
        self.buf.extend_from_slice(if fits { b",true\n" } else { b",false\n" });
    }

    /// Flushes the rows still buffered and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.w.write_all(&self.buf)?;
        self.w.flush()?;
        Ok(self.w)
    }
}

/// A grasp's approach columns: the best free direction, how many angles are free, and whether
/// it fits the opening; `(None, 0, false)` without current approaches.
pub(crate) fn approach_columns(g: &ExportGrasp) -> (Option<[f64; 3]>, u32, bool) {
    match &g.approach {
        Some(a) => (a.direction, a.free_angles, a.fits),
        None => (None, 0, false),
    }
}

/// Writes the whole table for `objects` to `w`.
pub fn write_csv<'a, W: Write>(
    objects: impl IntoIterator<Item = &'a ExportObject>,
    w: &mut W,
) -> io::Result<()> {
    let mut csv = CsvWriter::new(w)?;
    for o in objects {
        csv.write_object(o)?;
    }
    csv.finish()?;
    Ok(())
}

/// Appends a text field, quoted per RFC 4180 when it holds a comma, quote, CR or LF.
pub(crate) fn push_text(out: &mut Vec<u8>, s: &str) {
    if s.bytes().any(|b| matches!(b, b',' | b'"' | b'\r' | b'\n')) {
        out.push(b'"');
        for b in s.bytes() {
            if b == b'"' {
                out.push(b'"');
            }
            out.push(b);
        }
        out.push(b'"');
    } else {
        out.extend_from_slice(s.as_bytes());
    }
}

fn push_u64(out: &mut Vec<u8>, mut n: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[i..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testdata::{self, bits};

    fn bytes(objects: &[ExportObject]) -> Vec<u8> {
        let mut out = Vec::new();
        write_csv(objects, &mut out).unwrap();
        out
    }

    #[test]
    fn escaping_follows_rfc_4180() {
        let mut s = Vec::new();
        push_text(&mut s, "plain");
        push_text(&mut s, "a,b");
        push_text(&mut s, "say \"hi\"");
        push_text(&mut s, "two\nlines");
        push_text(&mut s, "cr\r");
        assert_eq!(
            String::from_utf8(s).unwrap(),
            "plain\"a,b\"\"say \"\"hi\"\"\"\"two\nlines\"\"cr\r\""
        );
    }

    #[test]
    fn rows_and_missing_values() {
        let text = String::from_utf8(bytes(&testdata::objects())).unwrap();
        assert_eq!(HEADER.split(',').count(), 32);
        let row0 = format!(
            "{HEADER}\n\"psb/12\"\"9,8\",\"mug, \"\"big\"\"\nred\",0,0.0,0.0,0.0,1.0,0.0,0.0,0.08,\
             -0.04,0.0,0.0,0.04,0.0,0.0,1.0,0.0,0.0,-1.0,-0.0,-0.0,0.1,0,50,3.3333333333333334e-8,\
             ,,,false,0,false\n"
        );
        assert!(text.starts_with(&row0), "{text}");
        // The grasp without quality has four empty fields, then no approach (none ran).
        assert!(text.contains(",0.30000000000000004,-1e-20,1e+21,0.0,0.0,-1.0,0.04,"), "{text}");
        assert!(text.contains(",,,,,,,false,0,false\nycb/box,,1,"), "{text}");
        assert!(text.ends_with(",,,,,,,false,0,false\n"));
        assert!(!text.contains("flat/empty"));
        // With approaches: the best direction, the flag, the count and the fit.
        let text = String::from_utf8(bytes(&testdata::with_approaches())).unwrap();
        // (The first object's category holds a newline: its rows span two lines.)
        let rows: Vec<&str> = text
            .lines()
            .skip(1)
            .filter(|l| l.contains(",true,") || l.contains(",false,"))
            .collect();
        assert_eq!(rows.len(), 4);
        assert!(rows[0].ends_with(",0.0,0.6,-0.8,true,12,true"), "{}", rows[0]);
        assert!(rows[1].ends_with(",,,,false,0,false"), "{}", rows[1]);
        assert!(rows[2].ends_with(",-1.0,0.0,0.0,true,36,true"), "{}", rows[2]);
        assert!(rows[3].ends_with(",,,,false,0,false"), "{}", rows[3]);
        let mut d = Vec::new();
        for v in [0u64, 7, 10, 4_294_967_295, u64::MAX] {
            d.clear();
            push_u64(&mut d, v);
            assert_eq!(String::from_utf8(d.clone()).unwrap(), v.to_string());
        }
    }

    #[test]
    fn deterministic_and_chunked() {
        let objects = testdata::objects();
        assert_eq!(bytes(&objects), bytes(&objects));
        // Many rows cross the chunk boundary without losing or reordering any.
        let mut big = testdata::objects();
        big[0].category = Some("x".into());
        let g = big[0].grasps.pop().unwrap();
        big[0].grasps =
            (0..5000).map(|i| crate::export::ExportGrasp { id: i, ..clone(&g) }).collect();
        let text = String::from_utf8(bytes(&big)).unwrap();
        assert_eq!(text.lines().count(), 1 + 5000 + 1);
        for (i, line) in text.split('\n').skip(2).take(4999).enumerate() {
            assert!(
                line.starts_with(&format!("\"psb/12\"\"9,8\",x,{},0.30000000000000004,", i + 1)),
                "{line}"
            );
        }
    }

    fn clone(g: &ExportGrasp) -> ExportGrasp {
        ExportGrasp { ..*g }
    }

    #[test]
    fn pandas_reads_what_was_written() {
        let objects = testdata::with_approaches();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.csv");
        std::fs::write(&path, bytes(&objects)).unwrap();
        let Some(doc) = testdata::check_exports(&["--csv".as_ref(), path.as_os_str()]) else {
            return;
        };
        let t = &doc["csv"][path.to_str().unwrap()];
        let dtypes = &t["dtypes"];
        assert_eq!(dtypes["grasp_id"], "int64");
        for c in [
            "center_x",
            "axis_z",
            "width",
            "contact2_y",
            "normal1_x",
            "pf",
            "epsilon",
            "successes",
            "samples",
        ] {
            assert_eq!(dtypes[c], "float64", "{c}");
        }
        for (c, want) in [
            ("approach_x", "float64"),
            ("approach_z", "float64"),
            ("collision_free", "bool"),
            ("free_approaches", "int64"),
            ("fits", "bool"),
        ] {
            assert_eq!(dtypes[c], want, "{c}");
        }
        let rows = t["rows_round_trip"].as_array().unwrap();
        let grasps: Vec<(&ExportObject, &ExportGrasp)> =
            objects.iter().flat_map(|o| o.grasps.iter().map(move |g| (o, g))).collect();
        assert_eq!(rows.len(), grasps.len());
        for (row, (o, g)) in rows.iter().zip(&grasps) {
            assert_eq!(row["key"], o.key.as_str());
            assert_eq!(row["category"].as_str(), o.category.as_deref());
            assert_eq!(row["grasp_id"], g.id);
            let want = [
                g.center[0],
                g.center[1],
                g.center[2],
                g.axis[0],
                g.axis[1],
                g.axis[2],
                g.width,
                g.contacts[0][0],
                g.contacts[0][1],
                g.contacts[0][2],
                g.contacts[1][0],
                g.contacts[1][1],
                g.contacts[1][2],
                g.normals[0][0],
                g.normals[0][1],
                g.normals[0][2],
                g.normals[1][0],
                g.normals[1][1],
                g.normals[1][2],
            ];
            let names = HEADER.split(',').skip(3).take(19);
            for (name, w) in names.zip(want) {
                // Exact through the round-trip parser that check_exports.py uses.
                assert_eq!(bits(&row[name]), w, "{name}");
            }
            // Missing values read as NaN; the count columns are float64 because some are missing.
            let same = |v: &serde_json::Value, want: Option<f64>| {
                let got = bits(v);
                want.map_or(got.is_nan(), |w| got == w)
            };
            assert!(same(&row["pf"], g.pf));
            assert!(same(&row["epsilon"], g.epsilon));
            assert!(same(&row["successes"], g.successes.map(f64::from)));
            assert!(same(&row["samples"], g.samples.map(f64::from)));
            let (direction, free, fits) = approach_columns(g);
            for (k, name) in ["approach_x", "approach_y", "approach_z"].iter().enumerate() {
                assert!(same(&row[*name], direction.map(|d| d[k])), "{name}");
            }
            assert_eq!(row["collision_free"], direction.is_some());
            assert_eq!(row["free_approaches"], free);
            assert_eq!(row["fits"], fits);
        }
        // A plain `read_csv` agrees to within one ulp (exactly, with pandas 3).
        let default_rows = t["rows"].as_array().unwrap();
        for (a, b) in default_rows.iter().zip(rows) {
            for name in HEADER.split(',').skip(3).take(19) {
                let (x, y) = (bits(&a[name]), bits(&b[name]));
                assert!((x - y).abs() <= y.abs() * 2.3e-16, "{name}: {x} vs {y}");
            }
        }
    }
}

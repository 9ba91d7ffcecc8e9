//! STL, binary and ascii. Every triangle gets three new vertices; merging coincident ones is the
//! cleaning step's job.
//!
//! Binary layout (all little-endian):
//!
//! ```text
//! offset 0    80 bytes   header, free text (some exporters start it with `solid`)
//! offset 80   u32        triangle count N
//! offset 84   N × 50     records: normal 3×f32, corners 3×3×f32, u16 attribute byte count
//! ```
//!
//! so a binary file is exactly `84 + 50 N` bytes. Ascii is `solid [name]`, then facets of
//! `facet normal nx ny nz / outer loop / vertex x y z (×3) / endloop / endfacet`, then
//! `endsolid [name]`; keywords are matched case-insensitively, several solids may follow each
//! other, normals are not read, and a loop of more than three vertices is fan-triangulated.
//!
//! Which one a file is: one that does not start with `solid` is binary. One that does is tried as
//! ascii first, and read as binary when that fails and its length fits the binary formula,
//! because binary headers that begin with `solid` are common.

use super::{Fan, Location, ParseError, Text, counted, finish, keyword_is, parse_f64, point, show};
use crate::math::Point3;
use crate::mesh::TriMesh;

/// Size of the binary header before the triangle count.
const HEADER_LEN: usize = 80;
/// Size of one binary triangle record.
const RECORD_LEN: usize = 50;

/// Parses an STL file's bytes, ascii or binary.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    if bytes.iter().all(|&b| b.is_ascii_whitespace()) {
        return Err(ParseError::Empty);
    }
    let start = bytes.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(0);
    let rest = &bytes[start..];
    let says_solid = rest.len() >= 5
        && rest[..5].eq_ignore_ascii_case(b"solid")
        && rest.get(5).is_none_or(|&b| b.is_ascii_whitespace());
    if says_solid {
        match parse_ascii(bytes) {
            Ok(mesh) => Ok(mesh),
            // Its length fits the binary formula exactly, so it is binary after all: report what
            // is wrong with it as binary.
            Err(_) if binary_size_matches(bytes) => parse_binary(bytes),
            Err(e) => Err(e),
        }
    } else {
        parse_binary(bytes)
    }
}

/// True when the file's length is exactly what its binary triangle count implies.
fn binary_size_matches(bytes: &[u8]) -> bool {
    declared_triangles(bytes).is_some_and(|n| expected_len(n) == bytes.len() as u64)
}

fn declared_triangles(bytes: &[u8]) -> Option<u32> {
    let b = bytes.get(HEADER_LEN..HEADER_LEN + 4)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn expected_len(triangles: u32) -> u64 {
    (HEADER_LEN + 4) as u64 + u64::from(triangles) * RECORD_LEN as u64
}

/// Reads binary STL.
fn parse_binary(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    let Some(n) = declared_triangles(bytes) else {
        return Err(ParseError::Truncated {
            at: Location::Byte(bytes.len()),
            message: format!(
                "binary stl needs at least {} bytes, this file has {}",
                HEADER_LEN + 4,
                bytes.len()
            ),
        });
    };
    let expected = expected_len(n);
    let available = bytes.len() - (HEADER_LEN + 4);
    if expected > bytes.len() as u64 {
        return Err(ParseError::CountTooLarge {
            at: Location::Byte(HEADER_LEN),
            declared: counted(u64::from(n), "triangle", "triangles"),
            available,
        });
    }
    if expected < bytes.len() as u64 {
        return Err(ParseError::Malformed {
            at: Location::Byte(HEADER_LEN),
            message: format!(
                "{} declared need {expected} bytes but the file has {}, \
                 so the count is wrong or this is not binary stl",
                counted(u64::from(n), "triangle", "triangles"),
                bytes.len()
            ),
        });
    }
    if n == 0 {
        return Err(ParseError::NoFaces);
    }
    let count = n as usize;
    if count > (u32::MAX / 3) as usize {
        return Err(ParseError::Unsupported {
            at: Location::Byte(HEADER_LEN),
            what: format!("{n} triangles (more than 2^32 - 1 vertices)"),
        });
    }
    let mut vertices: Vec<Point3> = Vec::with_capacity(3 * count);
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(count);
    let body = &bytes[HEADER_LEN + 4..];
    for (t, rec) in body.chunks_exact(RECORD_LEN).enumerate() {
        let at = HEADER_LEN + 4 + t * RECORD_LEN;
        for k in 0..3 {
            let c = |j: usize| {
                let o = 12 + 12 * k + 4 * j;
                f64::from(f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]))
            };
            let v = vertices.len();
            vertices.push(point(c(0), c(1), c(2), v, Location::Byte(at + 12 + 12 * k))?);
        }
        let v = (3 * t) as u32;
        faces.push([v, v + 1, v + 2]);
    }
    finish(vertices, faces)
}

/// Reads ascii STL.
fn parse_ascii(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    let mut t = Text::new(bytes);
    let mut vertices: Vec<Point3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let malformed = |t: &Text<'_>, expected: &str, found: Option<&[u8]>| match found {
        Some(tok) => ParseError::Malformed {
            at: t.at(),
            message: format!("expected {expected}, found {}", show(tok)),
        },
        None => ParseError::Truncated { at: t.at(), message: format!("expected {expected}") },
    };
    let mut tok = t.token(false);
    match tok {
        Some(s) if keyword_is(s, b"solid") => {}
        other => return Err(malformed(&t, "`solid`", other)),
    }
    // The solid's name is the rest of the line.
    t.rest_of_line();
    loop {
        tok = t.token(false);
        match tok {
            Some(s) if keyword_is(s, b"facet") => {}
            Some(s) if keyword_is(s, b"endsolid") => {
                t.rest_of_line();
                match t.token(false) {
                    None => break,
                    Some(s) if keyword_is(s, b"solid") => {
                        t.rest_of_line();
                        continue;
                    }
                    other => return Err(malformed(&t, "`solid` or the end of the file", other)),
                }
            }
            other => return Err(malformed(&t, "`facet` or `endsolid`", other)),
        }
        tok = t.token(false);
        if tok.is_some_and(|s| keyword_is(s, b"normal")) {
            // Normals are recomputed downstream; skip them unread, since exporters write
            // anything there, `nan` included.
            for _ in 0..3 {
                if t.token(false).is_none() {
                    return Err(malformed(&t, "a normal component", None));
                }
            }
            tok = t.token(false);
        }
        if !tok.is_some_and(|s| keyword_is(s, b"outer")) {
            return Err(malformed(&t, "`outer loop`", tok));
        }
        tok = t.token(false);
        if !tok.is_some_and(|s| keyword_is(s, b"loop")) {
            return Err(malformed(&t, "`loop`", tok));
        }
        let line = t.at();
        let mut fan = Fan::new();
        loop {
            tok = t.token(false);
            match tok {
                Some(s) if keyword_is(s, b"vertex") => {}
                Some(s) if keyword_is(s, b"endloop") => break,
                other => return Err(malformed(&t, "`vertex` or `endloop`", other)),
            }
            let mut xyz = [0.0f64; 3];
            for c in &mut xyz {
                tok = t.token(false);
                *c = match tok.and_then(parse_f64) {
                    Some(v) => v,
                    None => return Err(malformed(&t, "a vertex coordinate", tok)),
                };
            }
            let v = vertices.len();
            if v >= u32::MAX as usize {
                return Err(ParseError::Unsupported {
                    at: t.at(),
                    what: "a mesh of more than 2^32 - 1 vertices".to_string(),
                });
            }
            vertices.push(point(xyz[0], xyz[1], xyz[2], v, t.at())?);
            fan.push(v as u32, &mut faces);
        }
        if fan.len < 3 {
            return Err(ParseError::Malformed {
                at: line,
                message: format!("facet has {} vertices, at least 3 needed", fan.len),
            });
        }
        tok = t.token(false);
        if !tok.is_some_and(|s| keyword_is(s, b"endfacet")) {
            return Err(malformed(&t, "`endfacet`", tok));
        }
    }
    finish(vertices, faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::import::tests::{canonical, cube_stl_ascii, cube_stl_binary, fuzz};

    fn err(src: &[u8]) -> String {
        parse(src).expect_err("should fail").to_string()
    }

    const FACET: &str = "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  \
                         vertex 0 1 0\n endloop\nendfacet\n";

    #[test]
    fn ascii_and_binary_cubes_agree() {
        let ascii = parse(cube_stl_ascii().as_bytes()).expect("valid");
        assert_eq!(ascii.vertices.len(), 36);
        assert_eq!(ascii.faces[1], [3, 4, 5]);
        let binary = parse(&cube_stl_binary(b"exported")).expect("valid");
        assert_eq!(canonical(&binary), canonical(&ascii));
        // A binary header beginning with `solid` is still read as binary...
        let solid = parse(&cube_stl_binary(b"solid cube, but binary")).expect("valid");
        assert_eq!(canonical(&solid), canonical(&ascii));
        // ...even one whose header ends in a newline and looks like the start of ascii.
        let tricky = parse(&cube_stl_binary(b"solid cube\nfacet normal 0 0 1\n")).expect("valid");
        assert_eq!(canonical(&tricky), canonical(&ascii));
    }

    #[test]
    fn ascii_variants() {
        let two_solids = format!("solid a\n{FACET}endsolid a\nsolid b\n{FACET}endsolid b\n");
        assert_eq!(parse(two_solids.as_bytes()).expect("valid").faces.len(), 2);
        let crlf_upper = FACET.to_uppercase().replace('\n', "\r\n");
        let src = format!("SOLID\r\n{crlf_upper}ENDSOLID\r\n");
        assert_eq!(parse(src.as_bytes()).expect("valid").faces, vec![[0, 1, 2]]);
        let no_normal = "solid\nfacet outer loop vertex 0 0 0 vertex 1 0 0 vertex 1 1 0 \
                         vertex 0 1 0 endloop endfacet endsolid";
        let mesh = parse(no_normal.as_bytes()).expect("valid");
        assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3]]);
        let nan_normal = FACET.replace("normal 0 0 1", "normal nan nan nan");
        let src = format!("  solid x\n{nan_normal}endsolid x\n");
        assert_eq!(parse(src.as_bytes()).expect("valid").faces.len(), 1);
    }

    #[test]
    fn errors() {
        let facet = |corners: &str| {
            let src = format!(
                "solid x\nfacet normal 0 0 1\nouter loop\n{corners}endloop\nendfacet\nendsolid\n"
            );
            err(src.as_bytes())
        };
        assert_eq!(
            facet("vertex 0 0 0\nvertex 1 0 nan\nvertex 0 1 0\n"),
            "line 5: vertex 1 has a non-finite coordinate"
        );
        assert_eq!(
            facet("vertex 0 0 0\nvertex 1 0\n"),
            "line 6: expected a vertex coordinate, found `endloop`"
        );
        assert_eq!(
            facet("vertex 0 0 0\nvertex 1 0 0\n"),
            "line 3: facet has 2 vertices, at least 3 needed"
        );
        let cut = format!("solid x\n{FACET}");
        assert_eq!(err(cut.as_bytes()), "line 9: file ends early, expected `facet` or `endsolid`");
        assert_eq!(err(b"solid x\nendsolid x\n"), "no faces");
        assert_eq!(err(b"solid x\nfoo\n"), "line 2: expected `facet` or `endsolid`, found `foo`");

        let good = cube_stl_binary(b"binary");
        assert_eq!(
            err(&good[..50]),
            "byte 50: file ends early, binary stl needs at least 84 bytes, this file has 50"
        );
        assert_eq!(
            err(&good[..good.len() - 1]),
            "byte 80: 12 triangles declared, more than the 599 bytes that follow can hold"
        );
        let mut long = good.clone();
        long.push(0);
        assert_eq!(
            err(&long),
            "byte 80: 12 triangles declared need 684 bytes but the file has 685, so the count is wrong or this is not binary stl"
        );
        let mut absurd = good.clone();
        absurd[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(
            err(&absurd),
            "byte 80: 4294967295 triangles declared, more than the 600 bytes that follow can hold"
        );
        let mut nan = good.clone();
        nan[84 + 50 + 12 + 12 + 4..][..4].copy_from_slice(&f32::INFINITY.to_le_bytes());
        assert_eq!(err(&nan), "byte 158: vertex 4 has a non-finite coordinate");
        let mut solid_nan = cube_stl_binary(b"solid but binary");
        solid_nan[84 + 12..][..4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(err(&solid_nan), "byte 96: vertex 0 has a non-finite coordinate");
        let mut zero = good[..84].to_vec();
        zero[80..84].copy_from_slice(&0u32.to_le_bytes());
        assert_eq!(err(&zero), "no faces");
        // An ascii file that fails and whose size does not fit binary reports the ascii error.
        let mut bad = cube_stl_ascii();
        bad = bad.replacen("vertex 0 0 0", "vertex 0 0 zero", 1);
        assert!(err(bad.as_bytes()).ends_with("expected a vertex coordinate, found `zero`"));
    }

    #[test]
    fn survives_truncation_and_byte_flips() {
        fuzz(cube_stl_ascii().as_bytes(), parse);
        fuzz(&cube_stl_binary(b"solid"), parse);
        fuzz(&cube_stl_binary(b"plain"), parse);
    }
}

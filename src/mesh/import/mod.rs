//! Mesh file parsers: the [`Format`] a path names, the one [`ParseError`] every parser returns,
//! and [`parse`], which turns a whole file's bytes into a [`TriMesh`].
//!
//! Each format lives in its own module ([`obj`], [`off`], [`ply`], [`stl`], [`wrl`]) with a
//! `parse(bytes)` of the same shape. The parsers share the byte-level text cursor and number
//! scanners defined here. They all keep the same contract: polygons are fan-triangulated, faces
//! with repeated indices are kept (cleaning drops degenerate faces later), every index is in
//! range, every coordinate is finite, and a mesh without faces is an error. No declared count is
//! trusted for an allocation until it has been bounded by what the remaining bytes can hold, so
//! garbage input costs at most a small multiple of its own size in memory and never hangs. The
//! one exception is VRML's `USE`, which instantiates a node again by design; [`wrl`] bounds how
//! much re-reading it may do in all.

pub mod obj;
pub mod off;
pub mod ply;
pub mod stl;
pub mod wrl;

use std::fmt;
use std::path::Path;

use crate::math::Point3;
use crate::mesh::TriMesh;

/// A mesh file format that [`parse`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// Wavefront OBJ (text).
    Obj,
    /// Object File Format and its `COFF`/`NOFF`/`STOFF`... variants (text).
    Off,
    /// Stanford PLY, ascii or binary of either byte order.
    Ply,
    /// STL, ascii or binary.
    Stl,
    /// VRML 2.0 / VRML97 (text): the indexed face sets of its scene graph, transformed.
    Wrl,
}

impl Format {
    /// Every format [`parse`] reads.
    pub const ALL: [Format; 5] = [Format::Obj, Format::Off, Format::Ply, Format::Stl, Format::Wrl];

    /// By extension, case-insensitive (.obj .off .ply .stl, and .wrl or .vrml); None otherwise.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?;
        if ext.eq_ignore_ascii_case("vrml") {
            return Some(Format::Wrl);
        }
        Format::ALL.into_iter().find(|f| ext.eq_ignore_ascii_case(f.name()))
    }

    /// The lowercase extension without its dot: "obj", "off", "ply", "stl", "wrl".
    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "obj",
            Format::Off => "off",
            Format::Ply => "ply",
            Format::Stl => "stl",
            Format::Wrl => "wrl",
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where in a file a [`ParseError`] was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// A 1-based line number, for text formats (and the text header of PLY).
    Line(usize),
    /// A 0-based byte offset, for binary formats.
    Byte(usize),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Byte(n) => write!(f, "byte {n}"),
        }
    }
}

/// One error type for all parsers; messages lowercase, no final period, say what is wrong and
/// where (line number for text formats, byte offset or element index for binary).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    /// The file is empty or holds only whitespace.
    #[error("empty file")]
    Empty,
    /// The file parsed but holds no faces (a point cloud, only lines, or a zero face count).
    #[error("no faces")]
    NoFaces,
    /// Text or structure that the format does not allow.
    #[error("{at}: {message}")]
    Malformed { at: Location, message: String },
    /// The file ends before the data it declared or began is complete.
    #[error("{at}: file ends early, {message}")]
    Truncated { at: Location, message: String },
    /// A coordinate is NaN or infinite (or overflows to infinity). `vertex` is 0-based in file
    /// order.
    #[error("{at}: vertex {vertex} has a non-finite coordinate")]
    NonFinite { at: Location, vertex: usize },
    /// A face refers to a vertex that does not exist. `index` is as written in the file
    /// (1-based or negative for OBJ, 0-based elsewhere); `count` is the number of vertices it
    /// could refer to.
    #[error("{at}: vertex index {index} is out of range for {}", vertices(.count))]
    IndexOutOfRange { at: Location, index: i64, count: usize },
    /// A declared count is larger than the rest of the file could possibly hold, so the file is
    /// corrupt or truncated; nothing was allocated for it.
    #[error("{at}: {declared} declared, more than the {available} bytes that follow can hold")]
    CountTooLarge { at: Location, declared: String, available: usize },
    /// A valid but unsupported variant of a format (4-D or binary OFF, an unknown PLY type...).
    #[error("{at}: unsupported {what}")]
    Unsupported { at: Location, what: String },
}

/// Parse a whole file's bytes. Polygons are fan-triangulated; faces with repeated indices are
/// KEPT (a later cleaning step drops degenerate faces), but every index must be in range and every
/// coordinate finite.
pub fn parse(bytes: &[u8], format: Format) -> Result<TriMesh, ParseError> {
    match format {
        Format::Obj => obj::parse(bytes),
        Format::Off => off::parse(bytes),
        Format::Ply => ply::parse(bytes),
        Format::Stl => stl::parse(bytes),
        Format::Wrl => wrl::parse(bytes),
    }
}

// ---------------------------------------------------------------------------------------------
// Shared helpers for the format modules.

/// Builds the mesh, refusing one without faces.
fn finish(vertices: Vec<Point3>, faces: Vec<[u32; 3]>) -> Result<TriMesh, ParseError> {
    if faces.is_empty() {
        return Err(ParseError::NoFaces);
    }
    Ok(TriMesh::new(vertices, faces))
}

/// A vertex from three parsed coordinates, refusing NaN and infinities.
#[inline]
fn point(x: f64, y: f64, z: f64, vertex: usize, at: Location) -> Result<Point3, ParseError> {
    if x.is_finite() && y.is_finite() && z.is_finite() {
        Ok(Point3::new(x, y, z))
    } else {
        Err(ParseError::NonFinite { at, vertex })
    }
}

/// Vertex indices are `u32`, so no format may hold more vertices than that.
fn check_vertex_count(count: u64, at: Location) -> Result<(), ParseError> {
    if count > u64::from(u32::MAX) {
        return Err(ParseError::Unsupported {
            at,
            what: format!("a mesh of {count} vertices (more than 2^32 - 1)"),
        });
    }
    Ok(())
}

/// Fan-triangulates one polygon as its indices arrive: `first` is fixed, `prev` slides.
struct Fan {
    first: u32,
    prev: u32,
    len: usize,
}

impl Fan {
    #[inline]
    fn new() -> Fan {
        Fan { first: 0, prev: 0, len: 0 }
    }

    #[inline]
    fn push(&mut self, index: u32, faces: &mut Vec<[u32; 3]>) {
        match self.len {
            0 => self.first = index,
            1 => {}
            _ => faces.push([self.first, self.prev, index]),
        }
        self.prev = index;
        self.len += 1;
    }
}

/// A quoted, shortened rendering of a token for error messages; bytes outside printable ASCII
/// are escaped, so binary garbage stays readable.
fn show(token: &[u8]) -> String {
    const MAX: usize = 40;
    let cut = &token[..token.len().min(MAX)];
    let more = if token.len() > MAX { "..." } else { "" };
    format!("`{}{more}`", cut.escape_ascii())
}

/// `1 vertex`, `3 vertices`: a count with its noun in the right number.
fn counted(n: u64, one: &str, many: &str) -> String {
    if n == 1 { format!("1 {one}") } else { format!("{n} {many}") }
}

fn vertices(n: &usize) -> String {
    counted(*n as u64, "vertex", "vertices")
}

/// Powers of ten exactly representable in an `f64`.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Parses a decimal floating-point token, correctly rounded.
///
/// The common case (at most 19 digits, a mantissa below 2^53 and a power of ten up to 22) takes
/// Clinger's fast path: one exact operand times or divided by an exact power of ten, which IEEE
/// arithmetic rounds correctly. Anything else, including `nan` and `inf`, goes to the standard
/// library.
#[inline]
fn parse_f64(s: &[u8]) -> Option<f64> {
    let len = s.len();
    let mut i = 0;
    let neg = match s.first() {
        Some(b'-') => {
            i = 1;
            true
        }
        Some(b'+') => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut mantissa: u64 = 0;
    let mut digits = 0usize;
    while i < len && s[i].is_ascii_digit() {
        mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(s[i] - b'0'));
        digits += 1;
        i += 1;
    }
    let mut exp: i64 = 0;
    if i < len && s[i] == b'.' {
        i += 1;
        while i < len && s[i].is_ascii_digit() {
            mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(s[i] - b'0'));
            digits += 1;
            exp -= 1;
            i += 1;
        }
    }
    if digits == 0 {
        return parse_f64_slow(s);
    }
    if i < len && (s[i] == b'e' || s[i] == b'E') {
        i += 1;
        let exp_neg = match s.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let start = i;
        let mut e: i64 = 0;
        while i < len && s[i].is_ascii_digit() && i - start < 6 {
            e = e * 10 + i64::from(s[i] - b'0');
            i += 1;
        }
        if i == start {
            return parse_f64_slow(s);
        }
        exp += if exp_neg { -e } else { e };
    }
    if i != len || digits > 19 || mantissa > (1u64 << 53) || !(-22..=22).contains(&exp) {
        return parse_f64_slow(s);
    }
    let m = mantissa as f64;
    let v = if exp >= 0 { m * POW10[exp as usize] } else { m / POW10[(-exp) as usize] };
    Some(if neg { -v } else { v })
}

#[cold]
fn parse_f64_slow(s: &[u8]) -> Option<f64> {
    std::str::from_utf8(s).ok()?.parse::<f64>().ok()
}

/// Parses an unsigned decimal integer; `None` on anything else or on overflow.
#[inline]
fn parse_u64(s: &[u8]) -> Option<u64> {
    if s.is_empty() {
        return None;
    }
    let mut v: u64 = 0;
    for &b in s {
        if !b.is_ascii_digit() {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(u64::from(b - b'0'))?;
    }
    Some(v)
}

/// Parses a signed decimal integer with an optional sign; `None` on anything else or overflow.
#[inline]
fn parse_i64(s: &[u8]) -> Option<i64> {
    match s.first()? {
        b'-' => {
            let v = parse_u64(&s[1..])?;
            if v <= i64::MAX as u64 + 1 { Some((v as i64).wrapping_neg()) } else { None }
        }
        b'+' => i64::try_from(parse_u64(&s[1..])?).ok(),
        _ => i64::try_from(parse_u64(s)?).ok(),
    }
}

/// Case-insensitive keyword comparison for formats whose writers disagree on case (STL).
#[inline]
fn keyword_is(token: &[u8], keyword: &[u8]) -> bool {
    token.eq_ignore_ascii_case(keyword)
}

/// Whitespace for the text formats: every ASCII control byte and the space. Counting NUL and
/// friends as separators keeps binary garbage from forming one huge token.
#[inline]
fn is_space(b: u8) -> bool {
    b <= b' '
}

/// A byte cursor over a text format that counts lines. It never allocates; tokens are slices
/// of the input.
struct Text<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// The 1-based line `pos` is on.
    line: usize,
}

impl<'a> Text<'a> {
    /// Starts at the beginning, past a UTF-8 byte order mark if there is one.
    fn new(bytes: &'a [u8]) -> Text<'a> {
        let pos = if bytes.starts_with(b"\xEF\xBB\xBF") { 3 } else { 0 };
        Text { bytes, pos, line: 1 }
    }

    /// Starts at `pos`, which is on line `line`.
    fn at_offset(bytes: &'a [u8], pos: usize, line: usize) -> Text<'a> {
        Text { bytes, pos, line }
    }

    #[inline]
    fn at(&self) -> Location {
        Location::Line(self.line)
    }

    #[inline]
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }

    /// Bytes from the cursor to the end.
    #[inline]
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// Skips whitespace that stays on the current line.
    #[inline]
    fn skip_blank(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'\n' || !is_space(b) {
                break;
            }
            self.pos += 1;
        }
    }

    /// Skips whitespace across lines and, if `comments`, `#` comments to the end of their line.
    #[inline]
    fn skip_space(&mut self, comments: bool) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'\n' {
                self.line += 1;
                self.pos += 1;
            } else if is_space(b) {
                self.pos += 1;
            } else if comments && b == b'#' {
                self.skip_line();
            } else {
                break;
            }
        }
    }

    /// The run of non-space bytes at the cursor (empty at a space or the end).
    #[inline]
    fn word(&mut self) -> &'a [u8] {
        let start = self.pos;
        while let Some(&b) = self.bytes.get(self.pos) {
            if is_space(b) {
                break;
            }
            self.pos += 1;
        }
        &self.bytes[start..self.pos]
    }

    /// The next token on any line, `None` at the end of the input.
    #[inline]
    fn token(&mut self, comments: bool) -> Option<&'a [u8]> {
        self.skip_space(comments);
        if self.pos >= self.bytes.len() { None } else { Some(self.word()) }
    }

    /// The next token on the current line, `None` at its end.
    #[inline]
    fn token_in_line(&mut self) -> Option<&'a [u8]> {
        self.skip_blank();
        match self.peek() {
            None | Some(b'\n') => None,
            Some(_) => Some(self.word()),
        }
    }

    /// Moves past the next newline (or to the end of the input).
    #[inline]
    fn skip_line(&mut self) {
        match find_newline(&self.bytes[self.pos..]) {
            Some(k) => {
                self.pos += k + 1;
                self.line += 1;
            }
            None => self.pos = self.bytes.len(),
        }
    }

    /// The rest of the current line (without its newline), leaving the cursor after it.
    fn rest_of_line(&mut self) -> &'a [u8] {
        let start = self.pos;
        let end = match find_newline(&self.bytes[start..]) {
            Some(k) => start + k,
            None => self.bytes.len(),
        };
        self.pos = end;
        if end < self.bytes.len() {
            self.pos += 1;
            self.line += 1;
        }
        &self.bytes[start..end]
    }
}

/// Position of the first `\n`, eight bytes at a time.
#[inline]
fn find_newline(bytes: &[u8]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    const NL: u64 = LO * b'\n' as u64;
    let mut chunks = bytes.chunks_exact(8);
    let mut base = 0;
    for chunk in &mut chunks {
        let word = u64::from_le_bytes(chunk.try_into().expect("chunk of 8")) ^ NL;
        // A zero byte in `word` is a newline in the chunk (the classic has-zero-byte test).
        if (word.wrapping_sub(LO) & !word & HI) != 0 {
            return chunk.iter().position(|&b| b == b'\n').map(|k| base + k);
        }
        base += 8;
    }
    chunks.remainder().iter().position(|&b| b == b'\n').map(|k| base + k)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::path::PathBuf;

    /// The unit cube's corners, used by every format's tests.
    pub(super) const CUBE_V: [[f64; 3]; 8] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];

    /// The cube's six faces as quads (0-based), counter-clockwise seen from outside.
    pub(super) const CUBE_QUADS: [[u32; 4]; 6] =
        [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]];

    /// The cube's twelve triangles, fanned from each quad's first corner, as corner positions.
    pub(super) fn cube_triangles() -> Vec<[[f64; 3]; 3]> {
        let mut out = Vec::new();
        for q in CUBE_QUADS {
            for k in 1..3 {
                let t = [q[0], q[k], q[k + 1]];
                out.push(t.map(|i| CUBE_V[i as usize]));
            }
        }
        out
    }

    /// A mesh's triangles as corner positions, each rotated to start at its smallest corner
    /// (keeping the winding), sorted: equal for meshes with the same oriented triangle set
    /// however their vertices are indexed.
    pub(super) fn canonical(mesh: &TriMesh) -> Vec<[[f64; 3]; 3]> {
        let tris =
            (0..mesh.faces.len()).map(|f| mesh.triangle(f).map(|p| [p.x, p.y, p.z])).collect();
        canonical_corners(tris)
    }

    pub(super) fn canonical_corners(mut tris: Vec<[[f64; 3]; 3]>) -> Vec<[[f64; 3]; 3]> {
        let less = |a: &[f64; 3], b: &[f64; 3]| a.partial_cmp(b).expect("finite");
        for t in &mut tris {
            let k = (0..3).min_by(|&i, &j| less(&t[i], &t[j])).expect("three corners");
            t.rotate_left(k);
        }
        tris.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        tris
    }

    /// What every successful parse promises: faces, in-range indices, finite coordinates.
    pub(super) fn check_invariants(mesh: &TriMesh) -> Result<(), String> {
        if mesh.faces.is_empty() {
            return Err("no faces".to_string());
        }
        if let Some(f) =
            mesh.faces.iter().find(|f| f.iter().any(|&i| i as usize >= mesh.vertices.len()))
        {
            return Err(format!("face {f:?} out of range for {} vertices", mesh.vertices.len()));
        }
        if let Some(v) = mesh.vertices.iter().find(|v| !v.coords.iter().all(|c| c.is_finite())) {
            return Err(format!("non-finite vertex {v:?}"));
        }
        Ok(())
    }

    /// Parses every prefix of `bytes` (in up to 400 steps) and 300 seeded random byte flips,
    /// asserting that each call returns, and that what it returns keeps the mesh invariants.
    pub(super) fn fuzz(bytes: &[u8], parse: fn(&[u8]) -> Result<TriMesh, ParseError>) {
        let mut failures = Vec::new();
        let mut run = |input: &[u8], case: String| match std::panic::catch_unwind(|| parse(input)) {
            Err(_) => failures.push(format!("{case}: panicked")),
            Ok(Ok(mesh)) => {
                if let Err(e) = check_invariants(&mesh) {
                    failures.push(format!("{case}: {e}"));
                }
            }
            Ok(Err(_)) => {}
        };
        let step = (bytes.len() / 400).max(1);
        for len in (0..=bytes.len()).step_by(step) {
            run(&bytes[..len], format!("prefix of {len} bytes"));
        }
        // xorshift64: a fixed seed makes any failure reproducible.
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..300 {
            let mut input = bytes.to_vec();
            let flips = 1 + (next() % 4) as usize;
            for _ in 0..flips {
                let at = (next() % input.len() as u64) as usize;
                input[at] = next() as u8;
            }
            run(&input, format!("flip case {case}"));
        }
        assert!(failures.is_empty(), "parser misbehaved on: {failures:?}");
    }

    #[test]
    fn format_from_path() {
        assert_eq!(Format::from_path(Path::new("a/b.OBJ")), Some(Format::Obj));
        assert_eq!(Format::from_path(Path::new("x.off")), Some(Format::Off));
        assert_eq!(Format::from_path(Path::new("x.Ply")), Some(Format::Ply));
        assert_eq!(Format::from_path(Path::new("x.stl")), Some(Format::Stl));
        assert_eq!(Format::from_path(Path::new("x.wrl")), Some(Format::Wrl));
        assert_eq!(Format::from_path(Path::new("x.WRL")), Some(Format::Wrl));
        assert_eq!(Format::from_path(Path::new("x.vrml")), Some(Format::Wrl));
        assert_eq!(Format::from_path(Path::new("x.obj.gz")), None);
        assert_eq!(Format::from_path(Path::new("x.wrz")), None);
        assert_eq!(Format::from_path(Path::new("obj")), None);
        for f in Format::ALL {
            let path = PathBuf::from(format!("m.{}", f.name()));
            assert_eq!(Format::from_path(&path), Some(f));
        }
    }

    #[test]
    fn numbers() {
        for s in
            ["0", "-0.5", "1.25e3", "+7", "0.094795", "-1.5E-7", "123456789.123456789", ".5", "5."]
        {
            assert_eq!(parse_f64(s.as_bytes()), s.parse::<f64>().ok(), "{s}");
        }
        for s in ["1e400", "nan", "-inf", "1e-400", "0.1234567890123456789012", "9007199254740993"]
        {
            let ours = parse_f64(s.as_bytes()).expect(s);
            let std = s.parse::<f64>().expect(s);
            assert!(ours.to_bits() == std.to_bits() || (ours.is_nan() && std.is_nan()), "{s}");
        }
        for s in ["", "-", ".", "e5", "1e", "1.2.3", "1,5", "abc"] {
            assert_eq!(parse_f64(s.as_bytes()), None, "{s}");
        }
        assert_eq!(parse_i64(b"-9223372036854775808"), Some(i64::MIN));
        assert_eq!(parse_i64(b"9223372036854775808"), None);
        assert_eq!(parse_u64(b"18446744073709551616"), None);
        assert_eq!(find_newline(b"0123456789abcdef\nx"), Some(16));
        assert_eq!(find_newline(b"0123456789"), None);
    }

    /// The cube as OBJ quads, 1-based.
    pub(crate) const CUBE_OBJ: &str = "\
# unit cube
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
";

    /// The cube as plain OFF quads.
    pub(super) const CUBE_OFF: &str = "\
OFF
8 6 0
0 0 0
1 0 0
1 1 0
0 1 0
0 0 1
1 0 1
1 1 1
0 1 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4
4 1 2 6 5
4 2 3 7 6
4 3 0 4 7
";

    /// The cube as ascii PLY quads.
    pub(super) const CUBE_PLY_ASCII: &str = "\
ply
format ascii 1.0
comment unit cube
element vertex 8
property float x
property float y
property float z
element face 6
property list uchar int vertex_indices
end_header
0 0 0
1 0 0
1 1 0
0 1 0
0 0 1
1 0 1
1 1 1
0 1 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4
4 1 2 6 5
4 2 3 7 6
4 3 0 4 7
";

    /// The cube as binary PLY in either byte order, with mixed scalar types, extra vertex and
    /// face properties, a skipped list and an `edge` element between vertices and faces.
    pub(super) fn cube_ply_binary(big_endian: bool) -> Vec<u8> {
        let order = if big_endian { "binary_big_endian" } else { "binary_little_endian" };
        let mut out = format!(
            "ply\r\nformat {order} 1.0\r\ncomment mixed types\r\nobj_info cube\r\n\
             element vertex 8\r\nproperty double x\r\nproperty uchar red\r\n\
             property float32 y\r\nproperty int16 z\r\n\
             element edge 2\r\nproperty int vertex1\r\nproperty int vertex2\r\n\
             element face 6\r\nproperty uchar flags\r\n\
             property list uint ushort vertex_indices\r\n\
             property list uchar float texcoord\r\nend_header\r\n"
        )
        .into_bytes();
        macro_rules! put {
            ($v:expr) => {
                if big_endian {
                    out.extend_from_slice(&$v.to_be_bytes())
                } else {
                    out.extend_from_slice(&$v.to_le_bytes())
                }
            };
        }
        for [x, y, z] in CUBE_V {
            put!(x);
            put!(200u8);
            put!(y as f32);
            put!(z as i16);
        }
        for (a, b) in [(0i32, 1i32), (1, 2)] {
            put!(a);
            put!(b);
        }
        for q in CUBE_QUADS {
            put!(7u8);
            put!(4u32);
            for i in q {
                put!(i as u16);
            }
            put!(2u8);
            put!(0.5f32);
            put!(0.25f32);
        }
        out
    }

    /// STL facets of the cube's triangles as ascii, with upper-case keywords on one facet.
    pub(super) fn cube_stl_ascii() -> String {
        let mut out = String::from("solid cube\n");
        for (k, t) in cube_triangles().iter().enumerate() {
            let facet = if k == 3 { "FACET NORMAL" } else { "facet normal" };
            out.push_str(&format!("  {facet} 0 0 0\n    outer loop\n"));
            for p in t {
                out.push_str(&format!("      vertex {} {} {}\n", p[0], p[1], p[2]));
            }
            out.push_str("    endloop\n  endfacet\n");
        }
        out.push_str("endsolid cube\n");
        out
    }

    /// STL facets of the cube's triangles as binary, with the given 80-byte header prefix.
    pub(super) fn cube_stl_binary(header: &[u8]) -> Vec<u8> {
        let tris = cube_triangles();
        let mut out = vec![b' '; 80];
        out[..header.len()].copy_from_slice(header);
        out.extend_from_slice(&(tris.len() as u32).to_le_bytes());
        for t in &tris {
            out.extend_from_slice(&[0u8; 12]);
            for p in t {
                for c in p {
                    out.extend_from_slice(&(*c as f32).to_le_bytes());
                }
            }
            out.extend_from_slice(&[0u8; 2]);
        }
        out
    }

    /// The cube as a VRML `Shape` holding one `IndexedFaceSet` of quads (no header).
    pub(super) fn cube_wrl_shape() -> String {
        let points: Vec<String> =
            CUBE_V.iter().map(|p| format!("{} {} {}", p[0], p[1], p[2])).collect();
        let index: Vec<String> =
            CUBE_QUADS.iter().map(|q| format!("{} {} {} {} -1", q[0], q[1], q[2], q[3])).collect();
        format!(
            "Shape {{\n  geometry IndexedFaceSet {{\n    coord Coordinate {{ point [ {} ] }}\n    \
             coordIndex [ {} ]\n  }}\n}}\n",
            points.join(", "),
            index.join(" ")
        )
    }

    /// The cube as a whole VRML 2.0 file.
    pub(super) fn cube_wrl() -> String {
        format!("#VRML V2.0 utf8\n# unit cube\n{}", cube_wrl_shape())
    }

    /// One suite over every implementation: the cube in each encoding gives one triangle set.
    #[test]
    fn cube_is_the_same_in_every_format() {
        let want = canonical_corners(cube_triangles());
        let cases: Vec<(&str, Vec<u8>, Format)> = vec![
            ("obj quads", CUBE_OBJ.as_bytes().to_vec(), Format::Obj),
            ("off", CUBE_OFF.as_bytes().to_vec(), Format::Off),
            ("ply ascii", CUBE_PLY_ASCII.as_bytes().to_vec(), Format::Ply),
            ("ply binary le", cube_ply_binary(false), Format::Ply),
            ("ply binary be", cube_ply_binary(true), Format::Ply),
            ("stl ascii", cube_stl_ascii().into_bytes(), Format::Stl),
            ("stl binary", cube_stl_binary(b"binary cube"), Format::Stl),
            ("stl binary, solid header", cube_stl_binary(b"solid cube"), Format::Stl),
            ("wrl", cube_wrl().into_bytes(), Format::Wrl),
        ];
        for (name, bytes, format) in cases {
            let mesh = parse(&bytes, format).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(canonical(&mesh), want, "{name}");
            let indexed = !matches!(format, Format::Stl);
            assert_eq!(mesh.vertices.len(), if indexed { 8 } else { 36 }, "{name}");
            assert_eq!(mesh.faces.len(), 12, "{name}");
        }
    }

    #[test]
    fn every_format_survives_truncation_and_byte_flips() {
        fuzz(CUBE_OBJ.as_bytes(), obj::parse);
        fuzz(CUBE_OFF.as_bytes(), off::parse);
        fuzz(CUBE_PLY_ASCII.as_bytes(), ply::parse);
        fuzz(&cube_ply_binary(false), ply::parse);
        fuzz(&cube_ply_binary(true), ply::parse);
        fuzz(cube_stl_ascii().as_bytes(), stl::parse);
        fuzz(&cube_stl_binary(b"solid but binary"), stl::parse);
        fuzz(cube_wrl().as_bytes(), wrl::parse);
    }

    #[test]
    fn empty_input_is_refused_by_every_format() {
        for f in Format::ALL {
            for input in [&b""[..], b"  \r\n\n"] {
                let err = parse(input, f).expect_err(f.name());
                assert_eq!(err.to_string(), "empty file", "{f}");
            }
        }
    }

    /// Walks `dir` and returns every file with a mesh extension, sorted.
    fn mesh_files(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                mesh_files(&path, out);
            } else if Format::from_path(&path).is_some() {
                out.push(path);
            }
        }
    }

    /// Every real mesh in the shared corpus parses.
    #[test]
    fn every_shared_mesh_parses() {
        let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/meshes"));
        let mut files = Vec::new();
        mesh_files(dir, &mut files);
        files.sort();
        assert!(!files.is_empty(), "no mesh files under {}", dir.display());
        let mut failures = Vec::new();
        for path in &files {
            let format = Format::from_path(path).expect("filtered by extension");
            let result = std::fs::read(path)
                .map_err(|e| e.to_string())
                .and_then(|bytes| parse(&bytes, format).map_err(|e| e.to_string()));
            if let Err(e) = result.and_then(|mesh| check_invariants(&mesh)) {
                failures.push(format!("{}: {e}", path.display()));
            }
        }
        assert!(
            failures.is_empty(),
            "{} of {} meshes failed:\n{}",
            failures.len(),
            files.len(),
            failures.join("\n")
        );
    }
}

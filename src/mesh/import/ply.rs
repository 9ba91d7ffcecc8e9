//! Stanford PLY in all three encodings: `ascii`, `binary_little_endian` and
//! `binary_big_endian`.
//!
//! Layout: a text header, then the elements' data in header order.
//!
//! ```text
//! ply
//! format <ascii|binary_little_endian|binary_big_endian> 1.0
//! comment ... | obj_info ...                 anywhere in the header, ignored
//! element <name> <count>                      then its properties, in record order:
//! property <scalar type> <name>               e.g. `property float x`
//! property list <count type> <item type> <name>
//! end_header                                  the body starts after this line's `\n`
//! ```
//!
//! Scalar types are `char uchar short ushort int uint float double` (1, 1, 2, 2, 4, 4, 4, 8 bytes)
//! or their aliases `int8 uint8 int16 uint16 int32 uint32 float32 float64`. In binary bodies a
//! record is its properties packed with no padding, a list being its count followed by that many
//! items; in ascii bodies every value is one whitespace-separated token.
//!
//! Read: the first `vertex` element's `x`, `y`, `z` (any scalar types), and the `face`
//! element's `vertex_indices` (or `vertex_index`) list of any integer count and index types,
//! fan-triangulated.
//! Every other property and element (colours, normals, edges, materials) is skipped. Declared
//! counts are bounded by the smallest body they imply before anything is allocated.

use super::{
    Fan, Location, ParseError, Text, check_vertex_count, counted, finish, parse_f64, parse_i64,
    parse_u64, point, show,
};
use crate::math::Point3;
use crate::mesh::TriMesh;

/// Parses a PLY file's bytes, whichever its encoding.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    let header = Header::parse(bytes)?;
    let plan = Plan::new(&header)?;
    match header.encoding {
        Encoding::Ascii => read_ascii(bytes, &header, &plan),
        Encoding::Binary { big_endian } => read_binary(bytes, &header, &plan, big_endian),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Binary { big_endian: bool },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(name: &[u8]) -> Option<Scalar> {
        Some(match name {
            b"char" | b"int8" => Scalar::I8,
            b"uchar" | b"uint8" => Scalar::U8,
            b"short" | b"int16" => Scalar::I16,
            b"ushort" | b"uint16" => Scalar::U16,
            b"int" | b"int32" => Scalar::I32,
            b"uint" | b"uint32" => Scalar::U32,
            b"float" | b"float32" => Scalar::F32,
            b"double" | b"float64" => Scalar::F64,
            _ => return None,
        })
    }

    #[inline]
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The value in the first `size()` bytes of `b`, which the caller has bounds-checked.
    #[inline]
    fn read_f64(self, b: &[u8], big: bool) -> f64 {
        match self {
            Scalar::F32 => f32::from_bits(read_u32(b, big)) as f64,
            Scalar::F64 => f64::from_bits(read_u64(b, big)),
            _ => self.read_i64(b, big) as f64,
        }
    }

    /// The integer in the first `size()` bytes of `b`; floats are truncated (only integer types
    /// reach here, the header check sees to that).
    #[inline]
    fn read_i64(self, b: &[u8], big: bool) -> i64 {
        match self {
            Scalar::I8 => i64::from(b[0] as i8),
            Scalar::U8 => i64::from(b[0]),
            Scalar::I16 => i64::from(read_u16(b, big) as i16),
            Scalar::U16 => i64::from(read_u16(b, big)),
            Scalar::I32 => i64::from(read_u32(b, big) as i32),
            Scalar::U32 => i64::from(read_u32(b, big)),
            Scalar::F32 | Scalar::F64 => self.read_f64(b, big) as i64,
        }
    }
}

#[inline]
fn read_u16(b: &[u8], big: bool) -> u16 {
    let a = [b[0], b[1]];
    if big { u16::from_be_bytes(a) } else { u16::from_le_bytes(a) }
}

#[inline]
fn read_u32(b: &[u8], big: bool) -> u32 {
    let a = [b[0], b[1], b[2], b[3]];
    if big { u32::from_be_bytes(a) } else { u32::from_le_bytes(a) }
}

#[inline]
fn read_u64(b: &[u8], big: bool) -> u64 {
    let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
    if big { u64::from_be_bytes(a) } else { u64::from_le_bytes(a) }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: Vec<u8>,
    kind: Kind,
    line: usize,
}

#[derive(Debug)]
struct Element {
    name: Vec<u8>,
    count: u64,
    properties: Vec<Property>,
    line: usize,
}

impl Element {
    fn display_name(&self) -> String {
        String::from_utf8_lossy(&self.name).into_owned()
    }
}

/// The parsed header: encoding, elements, and where the body starts.
#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Offset of the body's first byte, its line (for ascii) and its length.
    body: usize,
    body_line: usize,
    body_len: usize,
    end_line: usize,
}

impl Header {
    fn parse(bytes: &[u8]) -> Result<Header, ParseError> {
        let mut t = Text::new(bytes);
        let Some(magic) = t.token(false) else {
            return Err(ParseError::Empty);
        };
        if magic != b"ply" || t.line != 1 {
            return Err(ParseError::Malformed {
                at: t.at(),
                message: format!("expected the `ply` magic line, found {}", show(magic)),
            });
        }
        t.skip_line();
        let mut encoding = None;
        let mut elements: Vec<Element> = Vec::new();
        loop {
            let Some(keyword) = t.token(false) else {
                return Err(ParseError::Truncated {
                    at: t.at(),
                    message: "the header has no `end_header` line".to_string(),
                });
            };
            let line = t.line;
            let at = t.at();
            let mut word = |what: &str| {
                t.token_in_line().ok_or_else(|| ParseError::Malformed {
                    at,
                    message: format!(
                        "`{}` line lacks its {what}",
                        String::from_utf8_lossy(keyword)
                    ),
                })
            };
            match keyword {
                b"format" => {
                    let name = word("encoding")?;
                    encoding = Some(match name {
                        b"ascii" => Encoding::Ascii,
                        b"binary_little_endian" => Encoding::Binary { big_endian: false },
                        b"binary_big_endian" => Encoding::Binary { big_endian: true },
                        _ => {
                            return Err(ParseError::Unsupported {
                                at,
                                what: format!("ply encoding {}", show(name)),
                            });
                        }
                    });
                }
                b"comment" | b"obj_info" => {}
                b"element" => {
                    let name = word("name")?.to_vec();
                    let count_tok = word("count")?;
                    let count = parse_u64(count_tok).ok_or_else(|| ParseError::Malformed {
                        at,
                        message: format!("expected an element count, found {}", show(count_tok)),
                    })?;
                    elements.push(Element { name, count, properties: Vec::new(), line });
                }
                b"property" => {
                    let ty = word("type")?;
                    let kind = if ty == b"list" {
                        let count = scalar(word("count type")?, at)?;
                        let item = scalar(word("item type")?, at)?;
                        if !count.is_integer() {
                            return Err(ParseError::Unsupported {
                                at,
                                what: "a list whose count type is not an integer".to_string(),
                            });
                        }
                        Kind::List { count, item }
                    } else {
                        Kind::Scalar(scalar(ty, at)?)
                    };
                    let name = word("name")?.to_vec();
                    let Some(element) = elements.last_mut() else {
                        return Err(ParseError::Malformed {
                            at,
                            message: "`property` before any `element`".to_string(),
                        });
                    };
                    element.properties.push(Property { name, kind, line });
                }
                b"end_header" => {
                    t.skip_line();
                    let Some(encoding) = encoding else {
                        return Err(ParseError::Malformed {
                            at,
                            message: "the header has no `format` line".to_string(),
                        });
                    };
                    return Ok(Header {
                        encoding,
                        elements,
                        body: t.pos,
                        body_line: t.line,
                        body_len: bytes.len() - t.pos,
                        end_line: line,
                    });
                }
                _ => {
                    return Err(ParseError::Malformed {
                        at,
                        message: format!("unknown header line starting with {}", show(keyword)),
                    });
                }
            }
            t.skip_line();
        }
    }
}

fn scalar(name: &[u8], at: Location) -> Result<Scalar, ParseError> {
    Scalar::from_name(name).ok_or_else(|| ParseError::Unsupported {
        at,
        what: format!("ply property type {}", show(name)),
    })
}

/// What a property means to us.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Coordinate(usize),
    Indices,
    Skip,
}

/// Which element holds what, after checking the header makes sense.
struct Plan {
    vertex: usize,
    vertex_count: usize,
    /// One role per property, per element.
    roles: Vec<Vec<Role>>,
}

impl Plan {
    fn new(header: &Header) -> Result<Plan, ParseError> {
        let elements = &header.elements;
        let end = Location::Line(header.end_line);
        let Some(vertex) = elements.iter().position(|e| e.name == b"vertex") else {
            return Err(ParseError::Malformed {
                at: end,
                message: "the header declares no `vertex` element".to_string(),
            });
        };
        let Some(face) = elements.iter().position(|e| e.name == b"face") else {
            return Err(ParseError::NoFaces);
        };
        let mut roles: Vec<Vec<Role>> =
            elements.iter().map(|e| vec![Role::Skip; e.properties.len()]).collect();
        for (axis, name) in [b"x", b"y", b"z"].into_iter().enumerate() {
            let e = &elements[vertex];
            let Some(k) = e.properties.iter().position(|p| p.name == name) else {
                return Err(ParseError::Malformed {
                    at: Location::Line(e.line),
                    message: format!("element vertex has no `{}` property", name[0] as char),
                });
            };
            if !matches!(e.properties[k].kind, Kind::Scalar(_)) {
                return Err(ParseError::Malformed {
                    at: Location::Line(e.properties[k].line),
                    message: format!(
                        "vertex property `{}` is a list, not a scalar",
                        name[0] as char
                    ),
                });
            }
            roles[vertex][k] = Role::Coordinate(axis);
        }
        let e = &elements[face];
        let Some(k) = e
            .properties
            .iter()
            .position(|p| p.name == b"vertex_indices" || p.name == b"vertex_index")
        else {
            return Err(ParseError::Malformed {
                at: Location::Line(e.line),
                message: "element face has no `vertex_indices` list".to_string(),
            });
        };
        match e.properties[k].kind {
            Kind::List { item, .. } if item.is_integer() => roles[face][k] = Role::Indices,
            _ => {
                return Err(ParseError::Malformed {
                    at: Location::Line(e.properties[k].line),
                    message: "`vertex_indices` must be a list of integers".to_string(),
                });
            }
        }

        // Bound every declared count by the smallest body it implies: in binary the scalars and
        // list counts of each record, in ascii one token and one separator per property.
        let available = header.body_len;
        let mut needed: u64 = 0;
        for e in elements {
            let per_record: u64 = match header.encoding {
                Encoding::Ascii => 2 * e.properties.len() as u64,
                Encoding::Binary { .. } => e
                    .properties
                    .iter()
                    .map(|p| match p.kind {
                        Kind::Scalar(s) => s.size() as u64,
                        Kind::List { count, .. } => count.size() as u64,
                    })
                    .sum(),
            };
            needed = needed.saturating_add(e.count.saturating_mul(per_record));
            let slack = u64::from(header.encoding == Encoding::Ascii);
            if needed.saturating_sub(slack) > available as u64 {
                return Err(ParseError::CountTooLarge {
                    at: Location::Line(e.line),
                    declared: counted(
                        e.count,
                        &format!("`{}` element", e.display_name()),
                        &format!("`{}` elements", e.display_name()),
                    ),
                    available,
                });
            }
        }
        let vertex_count = elements[vertex].count;
        check_vertex_count(vertex_count, Location::Line(elements[vertex].line))?;
        if elements[face].count == 0 {
            return Err(ParseError::NoFaces);
        }
        Ok(Plan { vertex, vertex_count: vertex_count as usize, roles })
    }
}

fn truncated(at: Location, e: &Element, i: u64) -> ParseError {
    ParseError::Truncated { at, message: format!("in {} {i} of {}", e.display_name(), e.count) }
}

fn too_few_corners(at: Location, i: u64, n: i64) -> ParseError {
    ParseError::Malformed { at, message: format!("face {i} has {n} vertices, at least 3 needed") }
}

/// A reservation for `count` records that no file of `available` bytes can make huge.
fn capacity(count: u64, available: usize) -> usize {
    count.min(available as u64 / 8) as usize
}

fn read_ascii(bytes: &[u8], header: &Header, plan: &Plan) -> Result<TriMesh, ParseError> {
    let mut t = Text::at_offset(bytes, header.body, header.body_line);
    let mut vertices: Vec<Point3> = Vec::with_capacity(plan.vertex_count);
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let vertex_count = plan.vertex_count;
    for (ei, e) in header.elements.iter().enumerate() {
        if e.properties.is_empty() {
            continue;
        }
        if e.name == b"face" {
            faces.reserve(capacity(e.count, header.body_len));
        }
        let roles = &plan.roles[ei];
        let is_vertex = ei == plan.vertex;
        for i in 0..e.count {
            let mut xyz = [0.0f64; 3];
            t.skip_space(false);
            let record_line = t.line;
            for (p, &role) in e.properties.iter().zip(roles) {
                let tok =
                    t.token(false).ok_or_else(|| truncated(Location::Line(record_line), e, i))?;
                match (p.kind, role) {
                    (Kind::Scalar(_), Role::Coordinate(axis)) => {
                        xyz[axis] = parse_f64(tok).ok_or_else(|| ParseError::Malformed {
                            at: t.at(),
                            message: format!(
                                "expected a coordinate of vertex {i}, found {}",
                                show(tok)
                            ),
                        })?;
                    }
                    (Kind::Scalar(_), _) => {}
                    (Kind::List { .. }, role) => {
                        let n = parse_u64(tok).ok_or_else(|| ParseError::Malformed {
                            at: t.at(),
                            message: format!(
                                "expected a list length in {} {i}, found {}",
                                e.display_name(),
                                show(tok)
                            ),
                        })?;
                        if role == Role::Indices {
                            if n < 3 {
                                return Err(too_few_corners(t.at(), i, n as i64));
                            }
                            let mut fan = Fan::new();
                            for _ in 0..n {
                                let tok = t
                                    .token(false)
                                    .ok_or_else(|| truncated(Location::Line(record_line), e, i))?;
                                let index =
                                    parse_i64(tok).ok_or_else(|| ParseError::Malformed {
                                        at: t.at(),
                                        message: format!(
                                            "expected a vertex index of face {i}, found {}",
                                            show(tok)
                                        ),
                                    })?;
                                if index < 0 || index as u64 >= vertex_count as u64 {
                                    return Err(ParseError::IndexOutOfRange {
                                        at: t.at(),
                                        index,
                                        count: vertex_count,
                                    });
                                }
                                fan.push(index as u32, &mut faces);
                            }
                        } else {
                            for _ in 0..n {
                                t.token(false)
                                    .ok_or_else(|| truncated(Location::Line(record_line), e, i))?;
                            }
                        }
                    }
                }
            }
            if is_vertex {
                let [x, y, z] = xyz;
                vertices.push(point(x, y, z, i as usize, Location::Line(record_line))?);
            }
        }
    }
    finish(vertices, faces)
}

/// The next `n` bytes at `*pos`, advancing it; `None` past the end.
#[inline]
fn take<'a>(bytes: &'a [u8], pos: &mut usize, n: usize) -> Option<&'a [u8]> {
    let b = bytes.get(*pos..pos.checked_add(n)?)?;
    *pos += n;
    Some(b)
}

fn read_binary(
    bytes: &[u8],
    header: &Header,
    plan: &Plan,
    big: bool,
) -> Result<TriMesh, ParseError> {
    let mut pos = header.body;
    let mut vertices: Vec<Point3> = Vec::with_capacity(plan.vertex_count);
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let vertex_count = plan.vertex_count;
    for (ei, e) in header.elements.iter().enumerate() {
        if e.properties.is_empty() {
            continue;
        }
        let roles = &plan.roles[ei];
        let is_vertex = ei == plan.vertex;
        if e.name == b"face" {
            faces.reserve(capacity(e.count, header.body_len));
        }

        // Records without lists have one size: take the element's block at once, and read the
        // vertex coordinates at fixed offsets inside each record.
        let fixed: Option<usize> = e
            .properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => Some(s.size()),
                Kind::List { .. } => None,
            })
            .sum();
        if let Some(stride) = fixed {
            let start = pos;
            let block = usize::try_from(e.count)
                .ok()
                .and_then(|count| count.checked_mul(stride))
                .and_then(|len| take(bytes, &mut pos, len))
                .ok_or_else(|| {
                    let done = (bytes.len() - start) / stride;
                    truncated(Location::Byte(start + done * stride), e, done as u64)
                })?;
            if is_vertex {
                let mut axes = [(0usize, Scalar::F32); 3];
                let mut offset = 0;
                for (p, &role) in e.properties.iter().zip(roles) {
                    let Kind::Scalar(s) = p.kind else {
                        unreachable!("fixed records have no lists")
                    };
                    if let Role::Coordinate(axis) = role {
                        axes[axis] = (offset, s);
                    }
                    offset += s.size();
                }
                let [(ox, tx), (oy, ty), (oz, tz)] = axes;
                for (i, rec) in block.chunks_exact(stride).enumerate() {
                    let x = tx.read_f64(&rec[ox..], big);
                    let y = ty.read_f64(&rec[oy..], big);
                    let z = tz.read_f64(&rec[oz..], big);
                    vertices.push(point(x, y, z, i, Location::Byte(start + i * stride))?);
                }
            }
            continue;
        }

        for i in 0..e.count {
            let record = pos;
            let mut xyz = [0.0f64; 3];
            for (p, &role) in e.properties.iter().zip(roles) {
                match p.kind {
                    Kind::Scalar(s) => {
                        let b = take(bytes, &mut pos, s.size())
                            .ok_or_else(|| truncated(Location::Byte(pos), e, i))?;
                        if let Role::Coordinate(axis) = role {
                            xyz[axis] = s.read_f64(b, big);
                        }
                    }
                    Kind::List { count, item } => {
                        let at = pos;
                        let b = take(bytes, &mut pos, count.size())
                            .ok_or_else(|| truncated(Location::Byte(at), e, i))?;
                        let n = count.read_i64(b, big);
                        if n < 0 {
                            return Err(ParseError::Malformed {
                                at: Location::Byte(at),
                                message: format!(
                                    "negative list length {n} in {} {i}",
                                    e.display_name()
                                ),
                            });
                        }
                        let items = usize::try_from(n)
                            .ok()
                            .and_then(|n| n.checked_mul(item.size()))
                            .and_then(|len| take(bytes, &mut pos, len))
                            .ok_or_else(|| truncated(Location::Byte(at), e, i))?;
                        if role == Role::Indices {
                            if n < 3 {
                                return Err(too_few_corners(Location::Byte(at), i, n));
                            }
                            let mut fan = Fan::new();
                            for (k, b) in items.chunks_exact(item.size()).enumerate() {
                                let index = item.read_i64(b, big);
                                if index < 0 || index as u64 >= vertex_count as u64 {
                                    return Err(ParseError::IndexOutOfRange {
                                        at: Location::Byte(at + count.size() + k * item.size()),
                                        index,
                                        count: vertex_count,
                                    });
                                }
                                fan.push(index as u32, &mut faces);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                let [x, y, z] = xyz;
                vertices.push(point(x, y, z, i as usize, Location::Byte(record))?);
            }
        }
    }
    finish(vertices, faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::import::tests::{CUBE_PLY_ASCII, canonical, cube_ply_binary, fuzz};

    fn err(src: &[u8]) -> String {
        parse(src).expect_err("should fail").to_string()
    }

    /// A binary PLY of one triangle with float vertices and a `uchar int` face list.
    fn triangle_binary(big: bool, xyz: [[f32; 3]; 3], face: &[i32]) -> Vec<u8> {
        let order = if big { "binary_big_endian" } else { "binary_little_endian" };
        let mut out = format!(
            "ply\nformat {order} 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
             property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        )
        .into_bytes();
        for p in xyz {
            for c in p {
                out.extend_from_slice(&if big { c.to_be_bytes() } else { c.to_le_bytes() });
            }
        }
        out.push(face.len() as u8);
        for &i in face {
            out.extend_from_slice(&if big { i.to_be_bytes() } else { i.to_le_bytes() });
        }
        out
    }

    const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

    #[test]
    fn ascii_with_extra_properties_and_elements() {
        let src = "ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nobj_info nothing\r\n\
                   element material 1\r\nproperty list uchar float rgb\r\nproperty uchar id\r\n\
                   element vertex 4\r\nproperty double x\r\nproperty uchar red\r\nproperty int y\r\n\
                   property float nx\r\nproperty short z\r\n\
                   element face 2\r\nproperty uchar flags\r\nproperty list int uint vertex_index\r\n\
                   property list uchar float texcoord\r\n\
                   element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\n\
                   end_header\r\n\
                   3 0.1 0.2 0.3 9\r\n\
                   0 255 0 0.5 0\r\n1.5 255 0 0.5 0\r\n1 255 1 0.5 0\r\n0 255 1 0.5 2\r\n\
                   1 4 0 1 2 3 6 0 0 1 0 1 1\r\n0 3 0 0 1 0\r\n\
                   0 1\r\n";
        let mesh = parse(src.as_bytes()).expect("valid");
        assert_eq!(mesh.vertices.len(), 4);
        assert_eq!(mesh.vertices[1], Point3::new(1.5, 0.0, 0.0));
        assert_eq!(mesh.vertices[3], Point3::new(0.0, 1.0, 2.0));
        assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3], [0, 0, 1]]);
    }

    #[test]
    fn binary_both_orders_and_elements_in_any_order() {
        for big in [false, true] {
            let mesh = parse(&triangle_binary(big, TRI, &[0, 1, 2])).expect("valid");
            assert_eq!(mesh.faces, vec![[0, 1, 2]]);
            assert_eq!(mesh.vertices[2], Point3::new(0.0, 1.0, 0.0));
        }
        // Faces before vertices, int8 list counts, uint8 coordinates.
        let mut src = b"ply\nformat binary_little_endian 1.0\nelement face 1\n\
                        property list int8 uint32 vertex_indices\nelement vertex 3\n\
                        property uint8 x\nproperty uint8 y\nproperty uint8 z\nend_header\n"
            .to_vec();
        src.push(3);
        for i in [2u32, 1, 0] {
            src.extend_from_slice(&i.to_le_bytes());
        }
        src.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 1, 0]);
        let mesh = parse(&src).expect("valid");
        assert_eq!(mesh.faces, vec![[2, 1, 0]]);
        assert_eq!(mesh.vertices[1], Point3::new(1.0, 0.0, 0.0));
    }

    #[test]
    fn cube_encodings_agree() {
        let ascii = canonical(&parse(CUBE_PLY_ASCII.as_bytes()).expect("valid"));
        assert_eq!(canonical(&parse(&cube_ply_binary(false)).expect("valid")), ascii);
        assert_eq!(canonical(&parse(&cube_ply_binary(true)).expect("valid")), ascii);
    }

    #[test]
    fn header_errors() {
        assert_eq!(err(b"solid x\n"), "line 1: expected the `ply` magic line, found `solid`");
        assert_eq!(
            err(b"ply\nformat ascii 1.0\nelement vertex 3\n"),
            "line 4: file ends early, the header has no `end_header` line"
        );
        assert_eq!(
            err(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty int64 x\nend_header\n"),
            "line 4: unsupported ply property type `int64`"
        );
        assert_eq!(
            err(b"ply\nformat binary_middle_endian 1.0\nend_header\n"),
            "line 2: unsupported ply encoding `binary_middle_endian`"
        );
        assert_eq!(
            err(b"ply\nproperty float x\nend_header\n"),
            "line 2: `property` before any `element`"
        );
        assert_eq!(
            err(b"ply\nelement vertex 0\nelement face 0\nend_header\n"),
            "line 4: the header has no `format` line"
        );
        const XY: &[u8] = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n\
                            property float y\n";
        const FACE: &[u8] = b"element face 1\nproperty list uchar int vertex_indices\n";
        assert_eq!(err(&[XY, b"end_header\n0 0\n"].concat()), "no faces");
        assert_eq!(
            err(&[XY, FACE, b"end_header\n"].concat()),
            "line 3: element vertex has no `z` property"
        );
        assert_eq!(
            err(&[XY, b"property float z\n", FACE, b"end_header\n"].concat()),
            "line 3: 1 `vertex` element declared, more than the 0 bytes that follow can hold"
        );
        assert_eq!(
            err(&[XY, b"property float z\n", FACE, b"end_header\n0 0 0\n3 0 0\n"].concat()),
            "line 11: file ends early, in face 0 of 1"
        );
        assert_eq!(
            err(b"ply\nformat ascii 1.0\nbogus\nend_header\n"),
            "line 3: unknown header line starting with `bogus`"
        );
        assert_eq!(
            err(b"ply\nformat ascii 1.0\nelement vertex -4\n"),
            "line 3: expected an element count, found `-4`"
        );
    }

    #[test]
    fn absurd_counts_are_refused_before_allocating() {
        let head = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n\
                    property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
        let mut src = head.as_bytes().to_vec();
        src.extend_from_slice(&[0u8; 64]);
        assert_eq!(
            err(&src),
            "line 3: 1000000000000 `vertex` elements declared, more than the 64 bytes that follow can hold"
        );
        let ascii = head.replace("binary_little_endian", "ascii") + "0 0 0\n";
        assert_eq!(
            err(ascii.as_bytes()),
            "line 3: 1000000000000 `vertex` elements declared, more than the 6 bytes that follow can hold"
        );
        // A huge element with no properties costs nothing and is not bounded; a huge list count
        // is caught when read.
        let mut src = triangle_binary(false, TRI, &[0, 1, 2]);
        let at = src.windows(10).position(|w| w == b"end_header").expect("header");
        src.splice(at..at, b"element nothing 18446744073709551615\n".iter().copied());
        assert_eq!(parse(&src).expect("valid").faces.len(), 1);
        let mut src = triangle_binary(false, TRI, &[0, 1, 2]);
        let n = src.len() - 13;
        src[n] = 255;
        assert_eq!(err(&src), format!("byte {n}: file ends early, in face 0 of 1"));
    }

    #[test]
    fn data_errors() {
        let src = triangle_binary(false, TRI, &[0, 1, 3]);
        let at = src.len() - 4;
        assert_eq!(err(&src), format!("byte {at}: vertex index 3 is out of range for 3 vertices"));
        let src = triangle_binary(true, TRI, &[0, -1, 2]);
        let at = src.len() - 8;
        assert_eq!(err(&src), format!("byte {at}: vertex index -1 is out of range for 3 vertices"));
        assert_eq!(
            err(&triangle_binary(false, TRI, &[0, 1])),
            format!(
                "byte {}: face 0 has 2 vertices, at least 3 needed",
                triangle_binary(false, TRI, &[0, 1]).len() - 9
            )
        );
        let nan = [[0.0, 0.0, 0.0], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]];
        let src = triangle_binary(false, nan, &[0, 1, 2]);
        let body = src.len() - 13 - 36;
        assert_eq!(err(&src), format!("byte {}: vertex 1 has a non-finite coordinate", body + 12));
        let src = triangle_binary(false, TRI, &[0, 1, 2]);
        let cut = &src[..src.len() - 20];
        assert_eq!(
            err(cut),
            "line 3: 3 `vertex` elements declared, more than the 29 bytes that follow can hold"
        );
        let cut = &src[..src.len() - 10];
        assert_eq!(err(cut), format!("byte {}: file ends early, in face 0 of 1", src.len() - 13));

        let ascii = |body: &str| {
            let s = format!(
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                 property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n{body}"
            );
            err(s.as_bytes())
        };
        assert_eq!(
            ascii("0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
            "line 13: vertex index 3 is out of range for 3 vertices"
        );
        assert_eq!(
            ascii("0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n"),
            "line 11: vertex 1 has a non-finite coordinate"
        );
        assert_eq!(
            ascii("0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n"),
            "line 11: expected a coordinate of vertex 1, found `x`"
        );
        assert_eq!(
            ascii("0 0 0\n1 0 0\n0 1 0\n3 0 1\n"),
            "line 13: file ends early, in face 0 of 1"
        );
        assert_eq!(
            ascii("0 0 0\n1 0 0\n0 1 0\nthree 0 1\n"),
            "line 13: expected a list length in face 0, found `three`"
        );
    }

    #[test]
    fn survives_truncation_and_byte_flips() {
        fuzz(&triangle_binary(true, TRI, &[0, 1, 2]), parse);
        fuzz(CUBE_PLY_ASCII.as_bytes(), parse);
    }
}

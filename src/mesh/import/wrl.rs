//! VRML 2.0 / VRML97 (`.wrl`): the polygons of every `IndexedFaceSet` the scene graph
//! instantiates, placed by the `Transform`s above them and merged into one mesh; everything else
//! is skipped.
//!
//! The file must open with `#VRML V2.0` (normally `#VRML V2.0 utf8`); VRML 1.0 and the X3D
//! classic encoding are refused by name. Outside strings, `#` starts a comment to the end of the
//! line and commas are whitespace. What is read:
//!
//! ```text
//! Transform { translation rotation scale scaleOrientation center children }
//!                             p' = T C R SR S SR^-1 C^-1 p, fields in any order
//! Group, Anchor, Billboard, Collision { children }      Billboard's turning to the viewer
//!                                                       and Collision's proxy are ignored
//! Switch { whichChoice choice }                         only the chosen node (default: none)
//! LOD { level }                                         only the first, most detailed level
//! Shape { geometry IndexedFaceSet { coord Coordinate { point [...] } coordIndex [...] ccw } }
//! DEF name <node>, USE name                             for any node, at any depth
//! ```
//!
//! `coordIndex` lists polygons of any size separated by `-1` (the last one may omit it); they are
//! fan-triangulated like OBJ's, `ccw FALSE` reverses their winding, and so does a `Transform`
//! whose scale mirrors (a negative product), so that faces that were outward stay outward. Every
//! point of a face set's `Coordinate` becomes a vertex, used or not. Any other node, and any
//! other field of the nodes above, is skipped by matching its brackets and braces; that includes
//! `Appearance`, normals, colours, texture coordinates, lights, viewpoints, sensors, scripts,
//! `Inline` (its url is not fetched), the primitives `Box`, `Sphere`, `Cylinder` and `Cone`,
//! `ElevationGrid`, `Extrusion`, line and point sets, and instances of prototypes, whose `PROTO`
//! and `EXTERNPROTO` declarations are skipped like `ROUTE` statements. A file whose instantiated
//! face sets hold no polygon at all has no faces, which is an error as in every format.
//!
//! `USE name` stands for the node of that name whose definition ends last before the `USE`; it
//! is instantiated again by re-reading that node's text where it stands now, so a shape or a
//! transform reused under another transform lands where that transform puts it. Re-reading is
//! bounded: all `USE`s together (and a `Switch` whose `whichChoice` comes after its `choice`,
//! which is read again once the choice is known) may re-read at most 256 times the file's size
//! (at least 16 MiB, at most 1 GiB), which keeps a file of nested `USE`s from expanding
//! exponentially. Nodes may nest [`MAX_DEPTH`] deep, each `USE` being instantiated counting as
//! one more level, which keeps a file of `Group { children [` repeated from overflowing the
//! stack. Errors name the line; a non-finite coordinate's `vertex` is its 0-based place in its
//! `point` list, or, when a transform overflows, in the whole mesh.

use std::collections::HashMap;

use super::{
    Fan, Location, ParseError, Text, check_vertex_count, finish, is_space, parse_f64, parse_i64,
    point, show,
};
use crate::math::{Matrix3, Point3, Vector3};
use crate::mesh::TriMesh;

/// The deepest nesting of nodes read; deeper files are refused rather than risking the stack.
pub const MAX_DEPTH: usize = 128;

/// Re-reading for `USE` may cost this many bytes per byte of the file...
const REPLAY_PER_BYTE: usize = 256;
/// ...but at least this many bytes...
const REPLAY_MIN: usize = 16 << 20;
/// ...and at most this many.
const REPLAY_MAX: usize = 1 << 30;

/// The `coordIndex` entry `-1`, which ends a face.
const END: u32 = u32::MAX;

/// Parses a VRML 2.0 file's bytes.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    let mut t = Text::new(bytes);
    t.skip_space(false);
    if t.peek().is_none() {
        return Err(ParseError::Empty);
    }
    header(&mut t)?;
    let budget = bytes.len().saturating_mul(REPLAY_PER_BYTE).clamp(REPLAY_MIN, REPLAY_MAX);
    let mut p = Parser {
        t,
        tok_pos: 0,
        tok_line: 1,
        defs: HashMap::new(),
        replaying: 0,
        budget,
        budget_total: budget,
        depth: 0,
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    p.statements()?;
    finish(p.vertices, p.faces)
}

/// Checks the first line: `#VRML V2.0` and an encoding, normally `utf8`.
fn header(t: &mut Text<'_>) -> Result<(), ParseError> {
    let at = t.at();
    let line = t.rest_of_line().trim_ascii_end();
    let only = "only vrml 2.0 (vrml97, `#VRML V2.0 utf8`) can be imported";
    let what = if let Some(rest) = line.strip_prefix(b"#VRML V2.0") {
        if rest.first().is_none_or(|&b| is_space(b)) {
            return Ok(());
        }
        format!("vrml version {}, {only}", show(line))
    } else if line.starts_with(b"#VRML V1.0") {
        format!("vrml 1.0 ({}), {only}; convert the file to vrml 2.0 first", show(line))
    } else if line.starts_with(b"#VRML") {
        format!("vrml version {}, {only}", show(line))
    } else if line.starts_with(b"#X3D") {
        format!("x3d classic encoding ({}), {only}", show(line))
    } else {
        return Err(ParseError::Malformed {
            at,
            message: format!("expected the vrml header `#VRML V2.0 utf8`, found {}", show(line)),
        });
    };
    Err(ParseError::Unsupported { at, what })
}

/// A token: a bracket or brace, a string (its bytes between the quotes, escapes kept), or a run
/// of other bytes (a number, a name, a keyword).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Tok<'a> {
    LBrace,
    RBrace,
    LBracket,
    RBracket,
    Str(&'a [u8]),
    Word(&'a [u8]),
    End,
}

/// Runs `f` out of line. Errors are built through it so that the formatting of their messages
/// takes no room in the frames of the recursive functions, which a deeply nested file stacks up
/// [`MAX_DEPTH`] times (unoptimised builds give every `format!` its own stack slots).
#[cold]
#[inline(never)]
fn cold<T>(f: impl FnOnce() -> T) -> T {
    f()
}

/// The token as error messages name it.
fn describe(tok: Tok<'_>) -> String {
    match tok {
        Tok::LBrace => "`{`".to_string(),
        Tok::RBrace => "`}`".to_string(),
        Tok::LBracket => "`[`".to_string(),
        Tok::RBracket => "`]`".to_string(),
        Tok::Str(s) => format!("the string {}", show(s)),
        Tok::Word(w) => show(w),
        Tok::End => "the end of the file".to_string(),
    }
}

/// Bytes that end a word besides whitespace.
#[inline]
fn is_delimiter(b: u8) -> bool {
    matches!(b, b',' | b'{' | b'}' | b'[' | b']' | b'"' | b'#')
}

/// A word that is a field value rather than a name: a number or a boolean.
#[inline]
fn is_scalar(w: &[u8]) -> bool {
    matches!(w.first(), Some(b'0'..=b'9' | b'+' | b'-' | b'.')) || w == b"TRUE" || w == b"FALSE"
}

/// VRML's reserved words, which name neither a node type nor a field.
fn is_keyword(w: &[u8]) -> bool {
    matches!(
        w,
        b"DEF"
            | b"USE"
            | b"NULL"
            | b"PROTO"
            | b"EXTERNPROTO"
            | b"ROUTE"
            | b"TO"
            | b"IS"
            | b"TRUE"
            | b"FALSE"
    )
}

/// What a node is read for: what its type must be to matter, and what reading it produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ctx {
    /// A scene-graph child: grouping nodes and shapes add their faces to the mesh.
    Child,
    /// A shape's `geometry`: an `IndexedFaceSet` adds its faces.
    Geometry,
    /// A face set's `coord`: a `Coordinate` gives its points.
    Coord,
    /// Anything else: read only for its `DEF`s and its syntax.
    Ignore,
}

/// Which items of a node list are scene-graph children; the others are ignored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pick {
    All,
    Only(i64),
    /// None for now, but remember where each item is (a `Switch` before its `whichChoice`).
    Record,
}

/// The nodes whose children are instantiated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Grouping {
    Plain,
    Transform,
    Switch,
    Lod,
}

/// A stretch of the file that holds one node: where it starts (its type name, or the `DEF` or
/// `USE` of a list item), on which line, and where it ends.
#[derive(Clone, Copy, Debug)]
struct Span {
    pos: usize,
    line: usize,
    end: usize,
}

/// The node being read, for error messages.
#[derive(Clone, Copy)]
struct Node<'a> {
    ty: &'a [u8],
    line: usize,
}

/// A `Transform`'s fields, as the file gives them.
#[derive(Clone, Copy, PartialEq)]
struct Xf {
    translation: [f64; 3],
    center: [f64; 3],
    scale: [f64; 3],
    rotation: [f64; 4],
    scale_orientation: [f64; 4],
}

impl Xf {
    const IDENTITY: Xf = Xf {
        translation: [0.0; 3],
        center: [0.0; 3],
        scale: [1.0; 3],
        rotation: [0.0, 0.0, 1.0, 0.0],
        scale_orientation: [0.0, 0.0, 1.0, 0.0],
    };

    /// The linear part and translation of `T C R SR S SR^-1 C^-1`.
    fn affine(&self) -> (Matrix3, Vector3) {
        let r = rotation(self.rotation);
        let sr = rotation(self.scale_orientation);
        let s = Matrix3::from_diagonal(&Vector3::from(self.scale));
        let linear = r * sr * s * sr.transpose();
        let c = Vector3::from(self.center);
        (linear, Vector3::from(self.translation) + c - linear * c)
    }

    /// Whether the transform mirrors, reversing the winding of what it places.
    fn mirrors(&self) -> bool {
        self.scale.iter().product::<f64>() < 0.0
    }
}

fn is_transform_field(f: &[u8]) -> bool {
    matches!(f, b"translation" | b"center" | b"scale" | b"rotation" | b"scaleOrientation")
}

/// The rotation by `angle` radians about the axis `(x, y, z)`, which need not be unit length; a
/// zero axis is no rotation.
fn rotation([x, y, z, angle]: [f64; 4]) -> Matrix3 {
    match nalgebra::Unit::try_new(Vector3::new(x, y, z), 0.0) {
        Some(axis) if angle != 0.0 => *nalgebra::Rotation3::from_axis_angle(&axis, angle).matrix(),
        _ => Matrix3::identity(),
    }
}

/// The faces a node produces are appended to `vertices` and `faces` in its own frame; each
/// `Transform` moves the stretch its children appended once they are read, so its fields may
/// come in any order and a reused node is placed by whatever encloses the `USE`.
struct Parser<'a> {
    t: Text<'a>,
    /// Where the last token `next` returned starts, and its line.
    tok_pos: usize,
    tok_line: usize,
    /// Every completed `DEF` of each name in file order (so by increasing `end`).
    defs: HashMap<&'a [u8], Vec<Span>>,
    /// How many re-readings are under way; their `DEF`s are registered already.
    replaying: usize,
    /// Bytes that re-reading may still cost, and what it started with.
    budget: usize,
    budget_total: usize,
    /// Nodes open around the cursor.
    depth: usize,
    vertices: Vec<Point3>,
    faces: Vec<[u32; 3]>,
}

impl<'a> Parser<'a> {
    #[inline]
    fn at(&self) -> Location {
        Location::Line(self.tok_line)
    }

    fn malformed(&self, message: String) -> ParseError {
        ParseError::Malformed { at: self.at(), message }
    }

    fn truncated(&self, message: String) -> ParseError {
        ParseError::Truncated { at: self.at(), message }
    }

    #[cold]
    #[inline(never)]
    fn too_deep(&self) -> ParseError {
        ParseError::Unsupported {
            at: self.at(),
            what: format!("nesting of nodes deeper than {MAX_DEPTH}"),
        }
    }

    // -- Tokens ---------------------------------------------------------------------------

    /// Skips whitespace, commas and comments.
    #[inline]
    fn skip_space(&mut self) {
        let t = &mut self.t;
        while let Some(&b) = t.bytes.get(t.pos) {
            match b {
                b'\n' => {
                    t.line += 1;
                    t.pos += 1;
                }
                b',' => t.pos += 1,
                b'#' => t.skip_line(),
                _ if is_space(b) => t.pos += 1,
                _ => break,
            }
        }
    }

    #[inline]
    fn next(&mut self) -> Result<Tok<'a>, ParseError> {
        self.skip_space();
        self.tok_pos = self.t.pos;
        self.tok_line = self.t.line;
        let Some(b) = self.t.peek() else {
            return Ok(Tok::End);
        };
        let tok = match b {
            b'{' => Tok::LBrace,
            b'}' => Tok::RBrace,
            b'[' => Tok::LBracket,
            b']' => Tok::RBracket,
            b'"' => return self.string(),
            _ => {
                let bytes = self.t.bytes;
                let start = self.t.pos;
                let mut end = start + 1;
                while let Some(&b) = bytes.get(end) {
                    if is_space(b) || is_delimiter(b) {
                        break;
                    }
                    end += 1;
                }
                self.t.pos = end;
                return Ok(Tok::Word(&bytes[start..end]));
            }
        };
        self.t.pos += 1;
        Ok(tok)
    }

    /// A string from its opening quote: `\` escapes the next byte.
    fn string(&mut self) -> Result<Tok<'a>, ParseError> {
        let bytes = self.t.bytes;
        let open = self.t.line;
        let start = self.t.pos + 1;
        let mut i = start;
        while let Some(&b) = bytes.get(i) {
            match b {
                b'"' => {
                    self.t.pos = i + 1;
                    return Ok(Tok::Str(&bytes[start..i]));
                }
                b'\\' => {
                    if bytes.get(i + 1) == Some(&b'\n') {
                        self.t.line += 1;
                    }
                    i += 2;
                }
                b'\n' => {
                    self.t.line += 1;
                    i += 1;
                }
                _ => i += 1,
            }
        }
        self.t.pos = bytes.len();
        Err(ParseError::Truncated {
            at: Location::Line(self.t.line),
            message: format!("the string opened on line {open} is not closed"),
        })
    }

    /// The token `n` ahead (1 is the next one), leaving the cursor where it is.
    fn peek_nth(&mut self, n: usize) -> Result<Tok<'a>, ParseError> {
        let saved = (self.t.pos, self.t.line, self.tok_pos, self.tok_line);
        let mut tok = Ok(Tok::End);
        for _ in 0..n {
            tok = self.next();
            if tok.is_err() {
                break;
            }
        }
        (self.t.pos, self.t.line, self.tok_pos, self.tok_line) = saved;
        tok
    }

    #[inline]
    fn peek(&mut self) -> Result<Tok<'a>, ParseError> {
        self.peek_nth(1)
    }

    /// The next word of a list opened on line `open`; None at its closing `]`.
    #[inline]
    fn list_word(&mut self, open: usize, what: &str) -> Result<Option<&'a [u8]>, ParseError> {
        match self.next()? {
            Tok::Word(w) => Ok(Some(w)),
            Tok::RBracket => Ok(None),
            Tok::End => {
                Err(cold(|| self.truncated(format!("the `[` opened on line {open} is not closed"))))
            }
            tok => Err(cold(|| {
                self.malformed(format!(
                    "expected {what} or `]` in the list opened on line {open}, found {}",
                    describe(tok)
                ))
            })),
        }
    }

    // -- Statements and nodes -------------------------------------------------------------

    /// The top level: nodes and the statements `statement` skips, to the end of the file.
    fn statements(&mut self) -> Result<(), ParseError> {
        loop {
            match self.next()? {
                Tok::End => return Ok(()),
                Tok::Word(w) if self.statement(w)? => {}
                Tok::Word(w) if !is_scalar(w) => {
                    self.node(w, Ctx::Child)?;
                }
                tok => {
                    return Err(cold(|| {
                        self.malformed(format!("expected a node, found {}", describe(tok)))
                    }));
                }
            }
        }
    }

    /// Skips the `PROTO`, `EXTERNPROTO` or `ROUTE` statement that the word `w` just read opens;
    /// false for any other word.
    fn statement(&mut self, w: &[u8]) -> Result<bool, ParseError> {
        match w {
            b"PROTO" => self.proto(false)?,
            b"EXTERNPROTO" => self.proto(true)?,
            b"ROUTE" => self.route()?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// `PROTO name [ interface ] { body }` or `EXTERNPROTO name [ interface ] urls`.
    fn proto(&mut self, external: bool) -> Result<(), ParseError> {
        let keyword = if external { "EXTERNPROTO" } else { "PROTO" };
        self.name(keyword)?;
        match self.next()? {
            Tok::LBracket => self.skip_group(Tok::RBracket)?,
            tok => {
                return Err(cold(|| {
                    self.malformed(format!(
                        "expected the `[` of the {keyword} interface, found {}",
                        describe(tok)
                    ))
                }));
            }
        }
        match (external, self.next()?) {
            (false, Tok::LBrace) => self.skip_group(Tok::RBrace),
            (true, Tok::LBracket) => self.skip_group(Tok::RBracket),
            (true, Tok::Str(_)) => Ok(()),
            (_, tok) => Err(cold(|| {
                self.malformed(format!(
                    "expected the {} of the {keyword}, found {}",
                    if external { "url" } else { "`{` of the body" },
                    describe(tok)
                ))
            })),
        }
    }

    /// Skips to the bracket or brace that closes the one just read (`close` is its partner),
    /// whatever lies between.
    fn skip_group(&mut self, close: Tok<'a>) -> Result<(), ParseError> {
        let mut open: Vec<(Tok<'a>, usize)> = vec![(close, self.tok_line)];
        while let Some(&(want, line)) = open.last() {
            let opener = if want == Tok::RBrace { "`{`" } else { "`[`" };
            match self.next()? {
                Tok::LBrace => open.push((Tok::RBrace, self.tok_line)),
                Tok::LBracket => open.push((Tok::RBracket, self.tok_line)),
                tok @ (Tok::RBrace | Tok::RBracket) => {
                    if tok != want {
                        return Err(cold(|| {
                            self.malformed(format!(
                                "{} closes the {opener} opened on line {line}",
                                describe(tok)
                            ))
                        }));
                    }
                    open.pop();
                }
                Tok::End => {
                    return Err(cold(|| {
                        self.truncated(format!("the {opener} opened on line {line} is not closed"))
                    }));
                }
                Tok::Str(_) | Tok::Word(_) => {}
            }
        }
        Ok(())
    }

    /// `ROUTE node.eventOut TO node.eventIn`, where the dots may stand apart.
    fn route(&mut self) -> Result<(), ParseError> {
        let line = self.tok_line;
        let bad = |p: &Self, tok: Tok<'_>| {
            p.malformed(format!(
                "expected `ROUTE node.event TO node.event` after the `ROUTE` on line {line}, \
                 found {}",
                describe(tok)
            ))
        };
        for _ in 0..4 {
            match self.next()? {
                Tok::Word(b"TO") => {
                    let target = match self.next()? {
                        Tok::Word(w) => w,
                        tok => return Err(bad(self, tok)),
                    };
                    let mut dangling = target.ends_with(b".");
                    if !dangling
                        && let Tok::Word(w) = self.peek()?
                        && w.starts_with(b".")
                    {
                        self.next()?;
                        dangling = w == b".";
                    }
                    if dangling {
                        match self.next()? {
                            Tok::Word(_) => {}
                            tok => return Err(bad(self, tok)),
                        }
                    }
                    return Ok(());
                }
                Tok::Word(_) => {}
                tok => return Err(bad(self, tok)),
            }
        }
        Err(cold(|| self.malformed(format!("the `ROUTE` on line {line} has no `TO`"))))
    }

    /// The name after `DEF`, `USE`, `PROTO`...
    fn name(&mut self, after: &str) -> Result<&'a [u8], ParseError> {
        match self.next()? {
            Tok::Word(w) if !is_scalar(w) && !is_keyword(w) => Ok(w),
            tok => Err(cold(|| {
                self.malformed(format!("expected a name after `{after}`, found {}", describe(tok)))
            })),
        }
    }

    /// One node whose first word `w` was just read: `NULL`, `USE name`, `DEF name Type { ... }`
    /// or `Type { ... }`. Gives the points of a `Coordinate` read for `Ctx::Coord`.
    fn node(&mut self, w: &'a [u8], ctx: Ctx) -> Result<Option<Vec<Point3>>, ParseError> {
        match w {
            b"NULL" => Ok(None),
            b"USE" => self.use_node(ctx),
            b"DEF" => self.def_node(ctx),
            _ if is_keyword(w) || is_scalar(w) => {
                Err(cold(|| self.malformed(format!("expected a node, found {}", show(w)))))
            }
            ty => self.typed(ty, ctx),
        }
    }

    /// `USE name`, after the `USE`.
    fn use_node(&mut self, ctx: Ctx) -> Result<Option<Vec<Point3>>, ParseError> {
        let use_pos = self.tok_pos;
        let span = self.name("USE").and_then(|name| self.lookup(name, use_pos))?;
        if ctx == Ctx::Ignore {
            // Its DEFs are registered already and it produces nothing here.
            return Ok(None);
        }
        self.replay(span, ctx)
    }

    /// `DEF name Type { ... }`, after the `DEF`.
    fn def_node(&mut self, ctx: Ctx) -> Result<Option<Vec<Point3>>, ParseError> {
        let name = self.name("DEF")?;
        let ty = match self.next()? {
            Tok::Word(ty) if !is_scalar(ty) && !is_keyword(ty) => ty,
            tok => {
                return Err(cold(|| {
                    self.malformed(format!(
                        "expected a node type after `DEF {}`, found {}",
                        name.escape_ascii(),
                        describe(tok)
                    ))
                }));
            }
        };
        let (pos, line) = (self.tok_pos, self.tok_line);
        let out = self.typed(ty, ctx)?;
        if self.replaying == 0 {
            let span = Span { pos, line, end: self.t.pos };
            self.defs.entry(name).or_default().push(span);
        }
        Ok(out)
    }

    /// The definition a `USE` at `use_pos` names: the last one completed before it.
    fn lookup(&self, name: &[u8], use_pos: usize) -> Result<Span, ParseError> {
        let defs = self.defs.get(name).map_or(&[][..], Vec::as_slice);
        match defs.partition_point(|d| d.end <= use_pos).checked_sub(1) {
            Some(k) => Ok(defs[k]),
            None => Err(cold(|| {
                self.malformed(format!(
                    "`USE {}` names no node defined before it",
                    name.escape_ascii()
                ))
            })),
        }
    }

    /// Reads the node at `span` again, for `ctx`, and comes back.
    fn replay(&mut self, span: Span, ctx: Ctx) -> Result<Option<Vec<Point3>>, ParseError> {
        let cost = span.end - span.pos;
        if cost > self.budget {
            return Err(cold(|| ParseError::Unsupported {
                at: self.at(),
                what: format!(
                    "instancing: the file's `USE`s re-read more than {} bytes of nodes in all",
                    self.budget_total
                ),
            }));
        }
        // A re-reading nests like a node (its frames are on the stack the same way).
        if self.depth >= MAX_DEPTH {
            return Err(self.too_deep());
        }
        self.budget -= cost;
        self.depth += 1;
        let saved = (self.t.pos, self.t.line);
        (self.t.pos, self.t.line) = (span.pos, span.line);
        self.replaying += 1;
        let out = match self.next()? {
            Tok::Word(w) => self.node(w, ctx)?,
            tok => {
                return Err(cold(|| {
                    self.malformed(format!("expected a node, found {}", describe(tok)))
                }));
            }
        };
        self.replaying -= 1;
        self.depth -= 1;
        (self.t.pos, self.t.line) = saved;
        Ok(out)
    }

    /// A node's `{ body }` after its type name `ty`, read as `ctx` wants.
    fn typed(&mut self, ty: &'a [u8], ctx: Ctx) -> Result<Option<Vec<Point3>>, ParseError> {
        let node = Node { ty, line: self.tok_line };
        match self.next()? {
            Tok::LBrace => {}
            tok => {
                return Err(cold(|| {
                    self.malformed(format!(
                        "expected `{{` after the node type {}, found {}",
                        show(ty),
                        describe(tok)
                    ))
                }));
            }
        }
        if self.depth >= MAX_DEPTH {
            return Err(self.too_deep());
        }
        self.depth += 1;
        let read = match (ctx, ty) {
            (Ctx::Child, b"Transform") => self.group(node, Grouping::Transform).map(|()| None),
            (Ctx::Child, b"Group" | b"Anchor" | b"Billboard" | b"Collision") => {
                self.group(node, Grouping::Plain).map(|()| None)
            }
            (Ctx::Child, b"Switch") => self.group(node, Grouping::Switch).map(|()| None),
            (Ctx::Child, b"LOD") => self.group(node, Grouping::Lod).map(|()| None),
            (Ctx::Child, b"Shape") => self.shape(node).map(|()| None),
            (Ctx::Geometry, b"IndexedFaceSet") => self.face_set(node).map(|()| None),
            (Ctx::Coord, b"Coordinate") => self.coordinate(node).map(Some),
            (Ctx::Coord, _) => Err(cold(|| ParseError::Unsupported {
                at: Location::Line(node.line),
                what: format!("`coord` node {}, only Coordinate is read", show(ty)),
            })),
            _ => self.ignored(node).map(|()| None),
        };
        self.depth -= 1;
        read
    }

    /// The next field name in the body of `node`, None at its closing brace; skips `ROUTE` and
    /// prototype statements, which may stand among fields.
    fn field(&mut self, node: Node<'a>) -> Result<Option<&'a [u8]>, ParseError> {
        loop {
            match self.next()? {
                Tok::RBrace => return Ok(None),
                Tok::Word(w) if self.statement(w)? => {}
                Tok::Word(w) if !is_scalar(w) && !is_keyword(w) => return Ok(Some(w)),
                Tok::End => {
                    return Err(cold(|| {
                        self.truncated(format!(
                            "the {} node opened on line {} is not closed",
                            show(node.ty),
                            node.line
                        ))
                    }));
                }
                tok => {
                    return Err(cold(|| {
                        self.malformed(format!(
                        "expected a field name or `}}` in the {} node opened on line {}, found {}",
                        show(node.ty),
                        node.line,
                        describe(tok)
                    ))
                    }));
                }
            }
        }
    }

    /// A node read only for its syntax and `DEF`s.
    fn ignored(&mut self, node: Node<'a>) -> Result<(), ParseError> {
        while self.field(node)?.is_some() {
            self.skip_value()?;
        }
        Ok(())
    }

    /// Whether the word `w` just read opens a node (`DEF`, `USE`, `NULL`, or a type and `{`).
    fn opens_node(&mut self, w: &[u8]) -> Result<bool, ParseError> {
        Ok(matches!(w, b"DEF" | b"USE" | b"NULL")
            || (!is_keyword(w) && !is_scalar(w) && self.peek()? == Tok::LBrace))
    }

    /// Skips the value of a field whose type is not known: a list, a node, or a run of numbers,
    /// booleans and strings (possibly empty, before the next field name).
    fn skip_value(&mut self) -> Result<(), ParseError> {
        match self.peek()? {
            Tok::LBracket => {
                self.next()?;
                let open = self.tok_line;
                loop {
                    match self.next()? {
                        Tok::RBracket => return Ok(()),
                        Tok::Str(_) => {}
                        Tok::Word(w) if is_scalar(w) => {}
                        Tok::Word(w) if self.statement(w)? => {}
                        Tok::Word(w) => {
                            if self.opens_node(w)? {
                                self.node(w, Ctx::Ignore)?;
                            }
                        }
                        Tok::End => {
                            return Err(cold(|| {
                                self.truncated(format!(
                                    "the `[` opened on line {open} is not closed"
                                ))
                            }));
                        }
                        tok => {
                            return Err(cold(|| {
                                self.malformed(format!(
                                    "expected a value or `]` in the list opened on line {open}, \
                                     found {}",
                                    describe(tok)
                                ))
                            }));
                        }
                    }
                }
            }
            Tok::Str(_) => self.skip_scalars(),
            Tok::Word(w) if is_scalar(w) => self.skip_scalars(),
            Tok::Word(b"IS") => {
                self.next()?;
                self.name("IS").map(|_| ())
            }
            Tok::Word(w @ (b"DEF" | b"USE" | b"NULL")) => {
                self.next()?;
                self.node(w, Ctx::Ignore).map(|_| ())
            }
            Tok::Word(w) if !is_keyword(w) && self.peek_nth(2)? == Tok::LBrace => {
                self.next()?;
                self.node(w, Ctx::Ignore).map(|_| ())
            }
            // The next field name or the closing brace: a field without a value, which `field`
            // then reads (or reports).
            _ => Ok(()),
        }
    }

    fn skip_scalars(&mut self) -> Result<(), ParseError> {
        loop {
            match self.peek()? {
                Tok::Str(_) => {}
                Tok::Word(w) if is_scalar(w) => {}
                _ => return Ok(()),
            }
            self.next()?;
        }
    }

    /// A node-valued field's value, read for `ctx`.
    fn sf_node(&mut self, field: &[u8], ctx: Ctx) -> Result<Option<Vec<Point3>>, ParseError> {
        match self.next()? {
            Tok::Word(w) if !is_scalar(w) => self.node(w, ctx),
            tok => Err(cold(|| {
                self.malformed(format!(
                    "expected a node after `{}`, found {}",
                    field.escape_ascii(),
                    describe(tok)
                ))
            })),
        }
    }

    // -- Grouping nodes -------------------------------------------------------------------

    fn group(&mut self, node: Node<'a>, kind: Grouping) -> Result<(), ParseError> {
        let (v0, f0) = (self.vertices.len(), self.faces.len());
        let mut xf = Xf::IDENTITY;
        let mut which: Option<i64> = None;
        // A Switch's choices read before its whichChoice: one is read again once it is known.
        let mut late: Vec<Span> = Vec::new();
        while let Some(f) = self.field(node)? {
            // One `?` after the match rather than one per arm keeps this recursive frame small.
            let read = match (kind, f) {
                (Grouping::Transform, _) if is_transform_field(f) => {
                    self.transform_field(f, &mut xf)
                }
                (Grouping::Plain | Grouping::Transform, b"children") => {
                    self.nodes(f, Pick::All, &mut late)
                }
                (Grouping::Switch, b"whichChoice") => self.integer(f).map(|k| which = Some(k)),
                (Grouping::Switch, b"choice" | b"children") => {
                    late.clear();
                    let pick = which.map_or(Pick::Record, Pick::Only);
                    self.nodes(f, pick, &mut late)
                }
                (Grouping::Lod, b"level" | b"children") => self.nodes(f, Pick::Only(0), &mut late),
                _ => self.skip_value(),
            };
            read?;
        }
        if let Some(k) = which
            && let Some(&span) = usize::try_from(k).ok().and_then(|k| late.get(k))
        {
            self.replay(span, Ctx::Child)?;
        }
        if kind == Grouping::Transform && xf != Xf::IDENTITY {
            self.place(&xf, v0, f0, node)?;
        }
        Ok(())
    }

    /// Reads the `Transform` field `f` (one `is_transform_field` accepts) into `xf`.
    #[inline(never)]
    fn transform_field(&mut self, f: &[u8], xf: &mut Xf) -> Result<(), ParseError> {
        match f {
            b"translation" => xf.translation = self.numbers(f)?,
            b"center" => xf.center = self.numbers(f)?,
            b"scale" => xf.scale = self.numbers(f)?,
            b"rotation" => xf.rotation = self.numbers(f)?,
            _ => xf.scale_orientation = self.numbers(f)?,
        }
        Ok(())
    }

    /// Moves what a transform's children appended (from vertex `v0` and face `f0` on).
    fn place(&mut self, xf: &Xf, v0: usize, f0: usize, node: Node<'a>) -> Result<(), ParseError> {
        let (linear, translation) = xf.affine();
        for (k, v) in self.vertices[v0..].iter_mut().enumerate() {
            let p = linear * v.coords + translation;
            if !p.iter().all(|c| c.is_finite()) {
                return Err(ParseError::NonFinite {
                    at: Location::Line(node.line),
                    vertex: v0 + k,
                });
            }
            *v = Point3::from(p);
        }
        if xf.mirrors() {
            for f in &mut self.faces[f0..] {
                f.swap(1, 2);
            }
        }
        Ok(())
    }

    /// A list of nodes (or one node without brackets); `pick` says which are children.
    fn nodes(&mut self, field: &[u8], pick: Pick, spans: &mut Vec<Span>) -> Result<(), ParseError> {
        match self.next()? {
            Tok::LBracket => {
                let open = self.tok_line;
                let mut k = 0;
                loop {
                    match self.next()? {
                        Tok::RBracket => return Ok(()),
                        Tok::Word(w) if self.statement(w)? => {}
                        Tok::Word(w) if !is_scalar(w) => {
                            self.item(w, k, pick, spans)?;
                            k += 1;
                        }
                        Tok::End => {
                            return Err(cold(|| {
                                self.truncated(format!(
                                    "the `[` opened on line {open} is not closed"
                                ))
                            }));
                        }
                        tok => {
                            return Err(cold(|| {
                                self.malformed(format!(
                                "expected a node or `]` in the `{}` list opened on line {open}, \
                                 found {}",
                                field.escape_ascii(),
                                describe(tok)
                            ))
                            }));
                        }
                    }
                }
            }
            Tok::Word(w) if !is_scalar(w) => self.item(w, 0, pick, spans),
            tok => Err(cold(|| {
                self.malformed(format!(
                    "expected a node or `[` after `{}`, found {}",
                    field.escape_ascii(),
                    describe(tok)
                ))
            })),
        }
    }

    /// Item `k` of a node list, whose first word `w` was just read.
    fn item(
        &mut self,
        w: &'a [u8],
        k: i64,
        pick: Pick,
        spans: &mut Vec<Span>,
    ) -> Result<(), ParseError> {
        let (pos, line) = (self.tok_pos, self.tok_line);
        let ctx = match pick {
            Pick::All => Ctx::Child,
            Pick::Only(j) if j == k => Ctx::Child,
            Pick::Only(_) | Pick::Record => Ctx::Ignore,
        };
        self.node(w, ctx)?;
        if pick == Pick::Record {
            spans.push(Span { pos, line, end: self.t.pos });
        }
        Ok(())
    }

    // -- Shapes and geometry --------------------------------------------------------------

    fn shape(&mut self, node: Node<'a>) -> Result<(), ParseError> {
        while let Some(f) = self.field(node)? {
            if f == b"geometry" {
                self.sf_node(f, Ctx::Geometry)?;
            } else {
                self.skip_value()?;
            }
        }
        Ok(())
    }

    fn face_set(&mut self, node: Node<'a>) -> Result<(), ParseError> {
        let mut points: Option<Vec<Point3>> = None;
        let mut index: Vec<u32> = Vec::new();
        // The largest index and its line, checked once the points are known.
        let mut largest: Option<(u64, usize)> = None;
        let mut ccw = true;
        while let Some(f) = self.field(node)? {
            match f {
                b"coord" => points = self.sf_node(f, Ctx::Coord)?,
                b"coordIndex" => self.coord_index(&mut index, &mut largest)?,
                b"ccw" => ccw = self.boolean(f)?,
                _ => self.skip_value()?,
            }
        }
        if index.is_empty() {
            return Ok(());
        }
        let Some(points) = points else {
            return Err(ParseError::Malformed {
                at: Location::Line(node.line),
                message: "the IndexedFaceSet has a coordIndex but no coord".to_string(),
            });
        };
        if let Some((i, line)) = largest
            && i >= points.len() as u64
        {
            return Err(ParseError::IndexOutOfRange {
                at: Location::Line(line),
                index: i64::try_from(i).unwrap_or(i64::MAX),
                count: points.len(),
            });
        }
        let base = self.vertices.len();
        check_vertex_count((base + points.len()) as u64, Location::Line(node.line))?;
        self.vertices.extend(points);
        let f0 = self.faces.len();
        let mut fan = Fan::new();
        for &i in &index {
            if i == END {
                fan = Fan::new();
            } else {
                // In range, and base + count fits in u32 (checked above).
                fan.push(base as u32 + i, &mut self.faces);
            }
        }
        if !ccw {
            for f in &mut self.faces[f0..] {
                f.swap(1, 2);
            }
        }
        Ok(())
    }

    /// `coordIndex [ i j k ... -1 ... ]` into `index`, faces ended by `END`. Faces of one or two
    /// corners are refused here, where their line is known; empty ones (`-1 -1`) are dropped.
    fn coord_index(
        &mut self,
        index: &mut Vec<u32>,
        largest: &mut Option<(u64, usize)>,
    ) -> Result<(), ParseError> {
        index.clear();
        *largest = None;
        let bracketed = self.peek()? == Tok::LBracket;
        if bracketed {
            self.next()?;
        }
        let open = self.tok_line;
        let mut corners = 0usize;
        let short = |p: &Self, corners: usize| {
            p.malformed(format!("a face in coordIndex has {corners} vertices, at least 3 needed"))
        };
        loop {
            let w = if bracketed {
                match self.list_word(open, "a vertex index")? {
                    Some(w) => w,
                    None => break,
                }
            } else {
                match self.next()? {
                    Tok::Word(w) => w,
                    tok => {
                        return Err(cold(|| {
                            self.malformed(format!(
                                "expected a vertex index in coordIndex, found {}",
                                describe(tok)
                            ))
                        }));
                    }
                }
            };
            let i = parse_i64(w).ok_or_else(|| {
                cold(|| {
                    self.malformed(format!(
                        "expected a vertex index in coordIndex, found {}",
                        show(w)
                    ))
                })
            })?;
            if i == -1 {
                if matches!(corners, 1 | 2) {
                    return Err(short(self, corners));
                }
                if corners > 0 {
                    index.push(END);
                }
                corners = 0;
            } else if i < 0 {
                return Err(cold(|| {
                    self.malformed(format!(
                        "vertex index {i} in coordIndex is invalid, \
                         only -1 (the end of a face) may be negative"
                    ))
                }));
            } else {
                let i = i as u64;
                if largest.is_none_or(|(max, _)| i > max) {
                    *largest = Some((i, self.tok_line));
                }
                // An index that does not fit is out of range, which `largest` reports.
                index.push(i.min(u64::from(END - 1)) as u32);
                corners += 1;
            }
            if !bracketed {
                break;
            }
        }
        if matches!(corners, 1 | 2) {
            return Err(short(self, corners));
        }
        Ok(())
    }

    /// A `Coordinate` node's points (none without a `point` field).
    fn coordinate(&mut self, node: Node<'a>) -> Result<Vec<Point3>, ParseError> {
        let mut points = Vec::new();
        while let Some(f) = self.field(node)? {
            if f == b"point" {
                points = self.points()?;
            } else {
                self.skip_value()?;
            }
        }
        Ok(points)
    }

    /// `point [ x y z, ... ]`, or one point without brackets.
    fn points(&mut self) -> Result<Vec<Point3>, ParseError> {
        let bracketed = self.peek()? == Tok::LBracket;
        if bracketed {
            self.next()?;
        }
        let open = self.tok_line;
        let mut out: Vec<Point3> = Vec::new();
        loop {
            let mut xyz = [0.0f64; 3];
            for (k, c) in xyz.iter_mut().enumerate() {
                let w = if bracketed {
                    match self.list_word(open, "a coordinate")? {
                        Some(w) => w,
                        None if k == 0 => return Ok(out),
                        None => {
                            return Err(cold(|| {
                                self.malformed(format!(
                                    "the point list ends inside point {}, \
                                     after {k} of its 3 coordinates",
                                    out.len()
                                ))
                            }));
                        }
                    }
                } else {
                    match self.next()? {
                        Tok::Word(w) => w,
                        tok => {
                            return Err(cold(|| {
                                self.malformed(format!(
                                    "expected a coordinate of point 0, found {}",
                                    describe(tok)
                                ))
                            }));
                        }
                    }
                };
                *c = parse_f64(w).ok_or_else(|| {
                    cold(|| {
                        self.malformed(format!(
                            "expected a coordinate of point {}, found {}",
                            out.len(),
                            show(w)
                        ))
                    })
                })?;
            }
            out.push(point(xyz[0], xyz[1], xyz[2], out.len(), self.at())?);
            if !bracketed {
                return Ok(out);
            }
        }
    }

    // -- Field values ---------------------------------------------------------------------

    /// `N` finite numbers, the value of `field`.
    fn numbers<const N: usize>(&mut self, field: &[u8]) -> Result<[f64; N], ParseError> {
        let mut out = [0.0; N];
        for x in &mut out {
            let tok = self.next()?;
            *x = match tok {
                Tok::Word(w) => match parse_f64(w) {
                    Some(v) if v.is_finite() => v,
                    Some(_) => {
                        return Err(cold(|| {
                            self.malformed(format!(
                                "`{}` has the non-finite value {}",
                                field.escape_ascii(),
                                show(w)
                            ))
                        }));
                    }
                    None => {
                        return Err(cold(|| {
                            self.malformed(format!(
                                "expected {N} numbers for `{}`, found {}",
                                field.escape_ascii(),
                                describe(tok)
                            ))
                        }));
                    }
                },
                _ => {
                    return Err(cold(|| {
                        self.malformed(format!(
                            "expected {N} numbers for `{}`, found {}",
                            field.escape_ascii(),
                            describe(tok)
                        ))
                    }));
                }
            };
        }
        Ok(out)
    }

    fn integer(&mut self, field: &[u8]) -> Result<i64, ParseError> {
        let tok = self.next()?;
        if let Tok::Word(w) = tok
            && let Some(i) = parse_i64(w)
        {
            return Ok(i);
        }
        Err(cold(|| {
            self.malformed(format!(
                "expected an integer for `{}`, found {}",
                field.escape_ascii(),
                describe(tok)
            ))
        }))
    }

    fn boolean(&mut self, field: &[u8]) -> Result<bool, ParseError> {
        match self.next()? {
            Tok::Word(b"TRUE") => Ok(true),
            Tok::Word(b"FALSE") => Ok(false),
            tok => Err(cold(|| {
                self.malformed(format!(
                    "expected TRUE or FALSE for `{}`, found {}",
                    field.escape_ascii(),
                    describe(tok)
                ))
            })),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Matrix4;
    use crate::mesh::import::tests::{
        canonical, canonical_corners, check_invariants, cube_triangles, cube_wrl, cube_wrl_shape,
        fuzz,
    };

    const HEADER: &str = "#VRML V2.0 utf8\n";

    /// Parses `body` after the header line, so the body starts on line 2.
    fn ok(body: &str) -> TriMesh {
        let src = format!("{HEADER}{body}");
        parse(src.as_bytes()).unwrap_or_else(|e| panic!("{e} in:\n{src}"))
    }

    fn err(body: &str) -> String {
        parse(format!("{HEADER}{body}").as_bytes()).expect_err("should fail").to_string()
    }

    /// The unit cube under a translation along x.
    fn cube_at(x: f64) -> String {
        format!("Transform {{ translation {x} 0 0 children [ {} ] }}\n", cube_wrl_shape())
    }

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-9, "{a} != {b}");
    }

    /// The bounding box of the corners of faces `faces`, as (min, max).
    fn bbox(mesh: &TriMesh, faces: std::ops::Range<usize>) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for f in faces {
            for p in mesh.triangle(f) {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        (lo, hi)
    }

    fn assert_box(mesh: &TriMesh, faces: std::ops::Range<usize>, lo: [f64; 3], hi: [f64; 3]) {
        let (l, h) = bbox(mesh, faces);
        for k in 0..3 {
            assert!((l[k] - lo[k]).abs() < 1e-9 && (h[k] - hi[k]).abs() < 1e-9, "{l:?} {h:?}");
        }
    }

    /// The x at which each cube of a mesh of whole cubes starts, sorted.
    fn cube_xs(mesh: &TriMesh) -> Vec<f64> {
        assert_eq!(mesh.faces.len() % 12, 0);
        let mut xs: Vec<f64> =
            (0..mesh.faces.len() / 12).map(|c| bbox(mesh, c * 12..c * 12 + 12).0[0]).collect();
        xs.sort_by(f64::total_cmp);
        xs
    }

    #[test]
    fn cube_and_transforms() {
        let cube = cube_wrl_shape();
        let mesh = ok(&cube);
        assert_eq!((mesh.vertices.len(), mesh.faces.len()), (8, 12));
        assert_eq!(canonical(&mesh), canonical_corners(cube_triangles()));
        close(mesh.signed_volume(), 1.0);

        let mesh = ok(&format!("Transform {{ scale 2 2 2 children [ {cube} ] }}"));
        close(mesh.signed_volume(), 8.0);
        assert_box(&mesh, 0..12, [0.0; 3], [2.0; 3]);

        // A rotation keeps the volume; its axis need not be unit length. Vertex 1 is (1, 0, 0),
        // which Rodrigues' formula turns to cos(a) x + sin(a) (k × x) + (1 - cos(a)) (k·x) k.
        let mesh = ok(&format!("Transform {{ rotation 1 2 3 0.9 children [ {cube} ] }}"));
        close(mesh.signed_volume(), 1.0);
        let k = Vector3::new(1.0, 2.0, 3.0).normalize();
        let x = Vector3::x();
        let (sin, cos) = 0.9f64.sin_cos();
        let want = x * cos + k.cross(&x) * sin + k * k.dot(&x) * (1.0 - cos);
        assert!((mesh.vertices[1].coords - want).norm() < 1e-12, "{:?}", mesh.vertices[1]);

        let mesh = ok(&format!("Transform {{ translation 5 -3 2 children [ {cube} ] }}"));
        close(mesh.signed_volume(), 1.0);
        let centre = mesh.aabb().expect("faces").center();
        assert!((centre - Point3::new(5.5, -2.5, 2.5)).norm() < 1e-12, "{centre:?}");

        // `center` is the fixed point of rotation and scale.
        let quarter = std::f64::consts::FRAC_PI_2;
        let mesh = ok(&format!(
            "Transform {{ center 0.5 0.5 0.5 rotation 0 0 1 {quarter} children [ {cube} ] }}"
        ));
        assert_box(&mesh, 0..12, [0.0; 3], [1.0; 3]);
        let mesh = ok(&format!("Transform {{ center 0.5 0.5 0.5 scale 2 2 2 children {cube} }}"));
        assert_box(&mesh, 0..12, [-0.5; 3], [1.5; 3]);
        // `scaleOrientation` turns the axes the scale stretches: x turned a quarter about z is y.
        let mesh = ok(&format!(
            "Transform {{ scale 3 1 1 scaleOrientation 0 0 1 {quarter} children [ {cube} ] }}"
        ));
        assert_box(&mesh, 0..12, [0.0; 3], [1.0, 3.0, 1.0]);
        close(mesh.signed_volume(), 3.0);

        // Every field at once, children first, against T C R SR S SR^-1 C^-1 multiplied out as
        // homogeneous matrices here.
        let mesh = ok(&format!(
            "Transform {{ children [ {cube} ] scale 1.5 0.5 2 center 0.2 -0.4 0.7 \
             scaleOrientation 0 1 1 0.6 translation 1 2 3 rotation -1 0.5 0.25 2.1 }}"
        ));
        let t = Matrix4::new_translation(&Vector3::new(1.0, 2.0, 3.0));
        let c = Matrix4::new_translation(&Vector3::new(0.2, -0.4, 0.7));
        let c_inv = Matrix4::new_translation(&Vector3::new(-0.2, 0.4, -0.7));
        let r = rotation([-1.0, 0.5, 0.25, 2.1]).to_homogeneous();
        let sr = rotation([0.0, 1.0, 1.0, 0.6]).to_homogeneous();
        let sr_inv = rotation([0.0, 1.0, 1.0, -0.6]).to_homogeneous();
        let s = Matrix4::new_nonuniform_scaling(&Vector3::new(1.5, 0.5, 2.0));
        let m = t * c * r * sr * s * sr_inv * c_inv;
        for (v, p) in mesh.vertices.iter().zip(crate::mesh::import::tests::CUBE_V) {
            let want = m.transform_point(&Point3::new(p[0], p[1], p[2]));
            assert!((v - want).norm() < 1e-12, "{v:?} != {want:?}");
        }
        close(mesh.signed_volume(), 1.5 * 0.5 * 2.0);

        // Nested transforms: the inner applies first.
        let mesh = ok(&format!(
            "Transform {{ translation 10 0 0 children Transform {{ scale 2 2 2 \
             children [ {cube} ] }} }}"
        ));
        assert_box(&mesh, 0..12, [10.0, 0.0, 0.0], [12.0, 2.0, 2.0]);
        let mesh = ok(&format!(
            "Transform {{ scale 2 2 2 children [ Transform {{ translation 10 0 0 \
             children [ {cube} ] }} ] }}"
        ));
        assert_box(&mesh, 0..12, [20.0, 0.0, 0.0], [22.0, 2.0, 2.0]);
    }

    #[test]
    fn def_and_use_instantiate_again_under_the_current_transform() {
        let cube = cube_wrl_shape();
        let quarter = std::f64::consts::FRAC_PI_2;
        let mesh = ok(&format!(
            "Transform {{ translation -5 0 0 children DEF C {cube} }}\n\
             Transform {{ translation 5 0 0 rotation 0 0 1 {quarter} children [ USE C ] }}\n"
        ));
        assert_eq!((mesh.vertices.len(), mesh.faces.len()), (16, 24));
        assert_box(&mesh, 0..12, [-5.0, 0.0, 0.0], [-4.0, 1.0, 1.0]);
        assert_box(&mesh, 12..24, [4.0, 0.0, 0.0], [5.0, 1.0, 1.0]);
        close(mesh.signed_volume(), 2.0);

        // A whole transform reused under another one; a USE at the top level.
        let mesh = ok(&format!(
            "DEF T Transform {{ translation 0 0 3 children [ {cube} ] }}\n\
             Transform {{ scale 2 2 2 children USE T }}\nUSE T\n"
        ));
        assert_eq!(mesh.faces.len(), 36);
        assert_box(&mesh, 0..12, [0.0, 0.0, 3.0], [1.0, 1.0, 4.0]);
        assert_box(&mesh, 12..24, [0.0, 0.0, 6.0], [2.0, 2.0, 8.0]);
        assert_box(&mesh, 24..36, [0.0, 0.0, 3.0], [1.0, 1.0, 4.0]);

        // A Coordinate defined in one face set (here one that is skipped, as KiCad's switch
        // models do with their line sets) and used by another.
        let mesh = ok("Shape { geometry IndexedLineSet { coord DEF P Coordinate { point [ \
                       0 0 0, 1 0 0, 0 1 0, 0 0 1 ] } coordIndex [ 0 1 -1 ] } }\n\
                       Shape { geometry IndexedFaceSet { coord USE P \
                       coordIndex [ 0 2 1 -1 0 1 3 -1 0 3 2 -1 1 2 3 ] } }\n");
        assert_eq!((mesh.vertices.len(), mesh.faces.len()), (4, 4));
        close(mesh.signed_volume(), 1.0 / 6.0);

        // A name defined twice: each USE takes the definition that ends last before it, and a
        // node cannot use itself.
        let mesh = ok(&format!(
            "DEF A Group {{ children [ {cube} ] }}\nUSE A\n\
             DEF A Transform {{ translation 100 0 0 children [ USE A ] }}\nUSE A\n"
        ));
        assert_eq!(cube_xs(&mesh), [0.0, 0.0, 100.0, 100.0]);

        // Appearances defined once and used everywhere, as KiCad writes them.
        let mesh = ok(&format!(
            "Shape {{ appearance Appearance {{ material DEF PIN-01 Material {{ \
             diffuseColor 0.8 0.8 0.7 }} }} }}\n\
             Transform {{ children [ {} ] }}\n",
            cube.replacen("Shape {", "Shape { appearance Appearance { material USE PIN-01 }", 1)
        ));
        assert_eq!(mesh.faces.len(), 12);

        // Sixty-four placed copies are well within the re-reading budget.
        let mut src = format!("DEF C {cube}");
        for k in 1..64 {
            src.push_str(&format!("Transform {{ translation {k} 0 0 children USE C }}\n"));
        }
        let mesh = ok(&src);
        assert_eq!(cube_xs(&mesh), (0..64).map(f64::from).collect::<Vec<_>>());
    }

    #[test]
    fn ccw_false_and_mirroring() {
        let cube = cube_wrl_shape();
        let flipped = cube.replace("coordIndex", "ccw FALSE coordIndex");
        let mesh = ok(&flipped);
        close(mesh.signed_volume(), -1.0);
        let reversed: Vec<[[f64; 3]; 3]> =
            cube_triangles().into_iter().map(|[a, b, c]| [a, c, b]).collect();
        assert_eq!(canonical(&mesh), canonical_corners(reversed));
        close(ok(&cube.replace("coordIndex", "ccw TRUE coordIndex")).signed_volume(), 1.0);
        // After `coordIndex` works the same.
        close(ok(&cube.replace("  }\n}", "  ccw FALSE }\n}")).signed_volume(), -1.0);

        // A mirroring transform reverses the winding too, so outward faces stay outward.
        let mesh = ok(&format!("Transform {{ scale -1 1 1 children [ {cube} ] }}"));
        close(mesh.signed_volume(), 1.0);
        assert_box(&mesh, 0..12, [-1.0, 0.0, 0.0], [0.0, 1.0, 1.0]);
        let mesh = ok(&format!("Transform {{ scale -1 1 1 children [ {flipped} ] }}"));
        close(mesh.signed_volume(), -1.0);
        let mesh = ok(&format!("Transform {{ scale -1 -1 1 children [ {cube} ] }}"));
        close(mesh.signed_volume(), 1.0);
    }

    #[test]
    fn comments_commas_crlf_and_kicad_layout() {
        let want = canonical(&ok(&cube_wrl_shape()));
        // KiCad's layout: a first shape that only defines a material, coordIndex before coord,
        // everything glued with commas, CRLF line ends.
        let kicad = "#VRML V2.0 utf8\r\n#kicad StepUp wrl exported\r\n\r\n# Copyright\r\n\
                     Shape {\r\n\tappearance Appearance {material DEF PLASTIC-01 Material {\r\n\
                     \t\tambientIntensity 0.271\r\n\t\tdiffuseColor 0.824 0.820 0.781\r\n\
                     \t\ttransparency 0.0\r\n\t\t}\r\n\t}\r\n}\r\n\
                     Shape { geometry IndexedFaceSet \r\n{ creaseAngle 0.50 coordIndex \
                     [0,3,2,1,-1,4,5,6,7,-1,0,1,5,4,-1,1,2,6,5,-1,2,3,7,6,-1,3,0,4,7,-1]\r\n\
                     coord Coordinate { point [0 0 0,1 0 0,1 1 0,0 1 0,0 0 1,1 0 1,1 1 1,0 1 1]\r\n\
                     }}\r\nappearance Appearance{material USE PLASTIC-01 }\r\n}\r\n";
        let mesh = parse(kicad.as_bytes()).expect("valid");
        assert_eq!(canonical(&mesh), want);

        // Commas anywhere (even doubled), comments glued to numbers and inside lists, tabs, no
        // `-1` after the last face, a byte order mark.
        let messy = "\u{feff}#VRML V2.0 utf8 # a comment on the header line\n\
                     Shape{geometry IndexedFaceSet{coord Coordinate{point[0,0,0,,1,0,0#comment\n\
                     1 1 0,0\t1 0 # more\n,0 0 1 1 0 1 1 1 1 0 1 1]}#}\n\
                     coordIndex[0 3 2 1 -1,4,5,6,7,-1 0 1 5 4 -1 1 2 6 5 -1 2 3 7 6 -1 3 0 4 7]}}";
        let mesh = parse(messy.as_bytes()).expect("valid");
        assert_eq!(canonical(&mesh), want);
        // Exponents and signs in coordinates; empty faces (`-1 -1`) are dropped.
        let mesh = ok("Shape { geometry IndexedFaceSet { coord Coordinate { point [ 0e0 -0 +0, \
                       1.0E+00 0 0, 0 .1e1 0. ] } coordIndex [ -1 0 1 2 -1 -1 ] } }");
        assert_eq!(mesh.faces, vec![[0, 1, 2]]);
        assert_eq!(mesh.vertices[2], Point3::new(0.0, 1.0, 0.0));
    }

    #[test]
    fn unknown_nodes_fields_and_statements_are_skipped() {
        let cube = cube_wrl_shape();
        let src = format!(
            r#"
PROTO Thing [
  field SFNode n Shape {{ geometry Box {{ }} }}
  field SFString s "}}]\" ["
  exposedField MFNode kids [ ]
] {{ Group {{ children IS kids }} }}
EXTERNPROTO Ext [ field SFInt32 a ] [ "urn:x" "http://example.com/x.wrl#Ext" ]
Thing {{ s "x" kids [ {cube} ] }}
WorldInfo {{ title "a \"quoted\" }} title" info [ "[", "{{" ] }}
NavigationInfo {{ type [ "EXAMINE", "ANY" ] headlight TRUE }}
Viewpoint {{ position 0 0 10 orientation 0 1 0 0 description "v" }}
DirectionalLight {{ direction 0 -1 0 }}
Background {{ skyColor [ 0 0 1, 1 1 1 ] skyAngle [ 1.2 ] }}
DEF Clock TimeSensor {{ loop TRUE cycleInterval 2 }}
DEF Turn OrientationInterpolator {{ key [ 0 1 ] keyValue [ 0 0 1 0, 0 0 1 3.14 ] }}
ROUTE Clock.fraction_changed TO Turn.set_fraction
ROUTE Turn . value_changed TO Spin . set_rotation
Script {{ url "javascript: function f() {{ return ']'; }}" field SFNode n NULL
  field SFFloat x 0.5 eventIn SFBool go directOutput TRUE }}
Mystery {{ a [ Inner {{ b Innermost {{ c "}}}}]]" }} }} ] d 1 2 3 e TRUE f Unknown {{ }} }}
Inline {{ url "other.wrl" }}
Shape {{ appearance Appearance {{ material Material {{ diffuseColor 1 0 0 }}
  texture ImageTexture {{ url "t.png" }} }} geometry Box {{ size 1 2 3 }} }}
Shape {{ geometry Sphere {{ radius 2 }} }}
Shape {{ geometry Cylinder {{ radius 1 height 2 }} }}
Shape {{ geometry Cone {{ }} }}
Shape {{ geometry PointSet {{ coord Coordinate {{ point [ 0 0 0 ] }} }} }}
Shape {{ geometry IndexedLineSet {{ coord Coordinate {{ point [ 0 0 0, 1 1 1 ] }}
  coordIndex [ 0 1 ] }} }}
Shape {{ geometry IndexedFaceSet {{
  color Color {{ color [ 1 0 0 ] }} colorIndex [ 0 0 0 -1 ] colorPerVertex FALSE
  normal Normal {{ vector [ 0 0 1 ] }} normalPerVertex TRUE
  texCoord TextureCoordinate {{ point [ 0 0 ] }} texCoordIndex [ 0 0 0 -1 ]
  solid FALSE convex TRUE creaseAngle 0.5
  coord Coordinate {{ point [ 100 0 0, 101 0 0, 100 1 0 ] }}
  coordIndex [ 0 1 2 -1 ]
  ROUTE a.b TO c.d
}} }}
Switch {{ whichChoice 1 choice [ {a} {b} {c} ] }}
Switch {{ choice [ {d} {e} ] whichChoice 0 }}
Switch {{ choice [ {a} ] }}
Switch {{ whichChoice 5 choice [ {a} ] }}
LOD {{ range [ 10 ] level [ {f} {a} ] }}
Collision {{ proxy {cube} children [ {g} ] }}
Anchor {{ url "x.wrl" description "go" children [ {h} ] }}
Billboard {{ axisOfRotation 0 1 0 children {i} }}
Group {{ children [ Transform {{ }} Group {{ }} Shape {{ }} ] bboxCenter 0 0 0 bboxSize -1 -1 -1 }}
"#,
            a = cube_at(-100.0),
            b = cube_at(20.0),
            c = cube_at(-200.0),
            d = cube_at(30.0),
            e = cube_at(-300.0),
            f = cube_at(50.0),
            g = cube_at(70.0),
            h = cube_at(80.0),
            i = cube_at(90.0),
        );
        let mesh = ok(&src);
        // The triangle of the face set with colours and normals, then the chosen cubes.
        assert_eq!(mesh.faces.len(), 1 + 6 * 12);
        assert_box(&mesh, 0..1, [100.0, 0.0, 0.0], [101.0, 1.0, 0.0]);
        let cubes = TriMesh::new(mesh.vertices.clone(), mesh.faces[1..].to_vec());
        assert_eq!(cube_xs(&cubes), [20.0, 30.0, 50.0, 70.0, 80.0, 90.0]);
        check_invariants(&mesh).expect("a valid mesh");
    }

    #[test]
    fn files_without_faces() {
        assert_eq!(err(""), "no faces");
        assert_eq!(err("# only a comment\n"), "no faces");
        assert_eq!(
            err("Shape { geometry Box { size 1 1 1 } }\nShape { geometry Sphere { } }"),
            "no faces"
        );
        assert_eq!(err("Group { children [ Shape { geometry IndexedFaceSet { } } ] }"), "no faces");
        assert_eq!(
            err("Shape { geometry IndexedFaceSet { coord Coordinate { point [ 0 0 0 ] } } }"),
            "no faces"
        );
        assert_eq!(parse(b"").expect_err("empty").to_string(), "empty file");
        assert_eq!(parse(b" \r\n\t\n").expect_err("blank").to_string(), "empty file");
    }

    #[test]
    fn broken_files_give_clear_errors() {
        let cube = cube_wrl_shape();
        // Truncated.
        assert_eq!(
            err(&cube[..cube.len() - 30]),
            "line 5: file ends early, the `[` opened on line 5 is not closed"
        );
        assert_eq!(
            err(&cube[..cube.len() - 3]),
            "line 6: file ends early, the `Shape` node opened on line 2 is not closed"
        );
        assert_eq!(
            err("WorldInfo { title \"unterminated\n}\n"),
            "line 4: file ends early, the string opened on line 2 is not closed"
        );
        assert_eq!(
            err("PROTO P [ ] { Group { children [ ] }\n"),
            "line 3: file ends early, the `{` opened on line 2 is not closed"
        );
        // Unbalanced brackets and braces.
        assert_eq!(
            err("Group { children [ Shape { }\n}\n"),
            "line 3: expected a node or `]` in the `children` list opened on line 2, found `}`"
        );
        assert_eq!(err("Group { }\n}\n"), "line 3: expected a node, found `}`");
        assert_eq!(
            err("Group { children [ ] ]\n}"),
            "line 2: expected a field name or `}` in the `Group` node opened on line 2, found `]`"
        );
        assert_eq!(
            err("Foo { bar [ 1 2 }\n"),
            "line 2: expected a value or `]` in the list opened on line 2, found `}`"
        );
        assert_eq!(
            err("PROTO P [ ] { Group { children [ } ] }"),
            "line 2: `}` closes the `[` opened on line 2"
        );
        // Indices.
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 4\n 8 -1")),
            "line 6: vertex index 8 is out of range for 8 vertices"
        );
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 -4 7 -1")),
            "line 5: vertex index -4 in coordIndex is invalid, \
             only -1 (the end of a face) may be negative"
        );
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 -1")),
            "line 5: a face in coordIndex has 2 vertices, at least 3 needed"
        );
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 4 7 -1 5")),
            "line 5: a face in coordIndex has 1 vertices, at least 3 needed"
        );
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 4 x -1")),
            "line 5: expected a vertex index in coordIndex, found `x`"
        );
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 4 99999999999999999999 -1")),
            "line 5: expected a vertex index in coordIndex, found `99999999999999999999`"
        );
        assert_eq!(
            err(&cube.replace("3 0 4 7 -1", "3 0 4 4294967296 -1")),
            "line 5: vertex index 4294967296 is out of range for 8 vertices"
        );
        // Points.
        assert_eq!(
            err(&cube.replace("1 0 0,", "1 zero 0,")),
            "line 4: expected a coordinate of point 1, found `zero`"
        );
        assert_eq!(
            err(&cube.replace("0 1 1 ]", "0 1 ]")),
            "line 4: the point list ends inside point 7, after 2 of its 3 coordinates"
        );
        assert_eq!(
            err(&cube.replace("1 0 0,", "1 1e999 0,")),
            "line 4: vertex 1 has a non-finite coordinate"
        );
        assert_eq!(
            err(&cube.replace("1 0 0,", "1 nan 0,")),
            "line 4: vertex 1 has a non-finite coordinate"
        );
        assert_eq!(
            err(&cube.replace("point [", "point [ {")),
            "line 4: expected a coordinate or `]` in the list opened on line 4, found `{`"
        );
        // Transforms.
        assert_eq!(
            err(&format!("Transform {{ scale 1e999 1 1 children [ {cube} ] }}")),
            "line 2: `scale` has the non-finite value `1e999`"
        );
        assert_eq!(
            err(&format!("Transform {{ scale 1 1 children [ {cube} ] }}")),
            "line 2: expected 3 numbers for `scale`, found `children`"
        );
        assert_eq!(
            err(&format!(
                "Transform {{ scale 1e300 1 1 children [ {} ] }}",
                cube.replace("1 0 0,", "1e300 0 0,")
            )),
            "line 2: vertex 1 has a non-finite coordinate"
        );
        // Headers.
        let refuse = |src: &str| parse(src.as_bytes()).expect_err("refused").to_string();
        assert_eq!(
            refuse("#VRML V1.0 ascii\nSeparator { }\n"),
            "line 1: unsupported vrml 1.0 (`#VRML V1.0 ascii`), only vrml 2.0 (vrml97, \
             `#VRML V2.0 utf8`) can be imported; convert the file to vrml 2.0 first"
        );
        assert_eq!(
            refuse("#X3D V3.0 utf8\nPROFILE Immersive\n"),
            "line 1: unsupported x3d classic encoding (`#X3D V3.0 utf8`), only vrml 2.0 \
             (vrml97, `#VRML V2.0 utf8`) can be imported"
        );
        assert_eq!(
            refuse("#VRML V2.1 utf8\n"),
            "line 1: unsupported vrml version `#VRML V2.1 utf8`, only vrml 2.0 (vrml97, \
             `#VRML V2.0 utf8`) can be imported"
        );
        assert_eq!(
            refuse(&cube),
            "line 1: expected the vrml header `#VRML V2.0 utf8`, found `Shape {`"
        );
        // Names and nodes.
        assert_eq!(
            err(&format!("{cube}Transform {{ children USE Nope }}")),
            "line 8: `USE Nope` names no node defined before it"
        );
        assert_eq!(
            err(&format!("Transform {{ children USE C }}\nDEF C {cube}")),
            "line 2: `USE C` names no node defined before it"
        );
        assert_eq!(
            err("DEF G Group { children [ USE G ] }"),
            "line 2: `USE G` names no node defined before it"
        );
        assert_eq!(err("DEF 7 Group { }"), "line 2: expected a name after `DEF`, found `7`");
        assert_eq!(err("DEF A USE B"), "line 2: expected a node type after `DEF A`, found `USE`");
        assert_eq!(
            err("Shape Box { }"),
            "line 2: expected `{` after the node type `Shape`, found `Box`"
        );
        assert_eq!(err("0.5"), "line 2: expected a node, found `0.5`");
        assert_eq!(
            err("Group { children [ 1 ] }"),
            "line 2: expected a node or `]` in the `children` list opened on line 2, found `1`"
        );
        assert_eq!(
            err("Shape { geometry IndexedFaceSet { coordIndex [ 0 1 2 ] } }"),
            "line 2: the IndexedFaceSet has a coordIndex but no coord"
        );
        assert_eq!(
            err(&format!(
                "DEF S {cube}Shape {{ geometry IndexedFaceSet {{ coord USE S \
                 coordIndex [ 0 1 2 ] }} }}"
            )),
            "line 2: unsupported `coord` node `Shape`, only Coordinate is read"
        );
        assert_eq!(
            err("Shape { geometry IndexedFaceSet { ccw 0 } }"),
            "line 2: expected TRUE or FALSE for `ccw`, found `0`"
        );
        assert_eq!(
            err("Switch { whichChoice x }"),
            "line 2: expected an integer for `whichChoice`, found `x`"
        );
        assert_eq!(err("ROUTE a.b c.d e.f g.h\n"), "line 2: the `ROUTE` on line 2 has no `TO`");
        assert_eq!(
            err("ROUTE a.b TO\n"),
            "line 3: expected `ROUTE node.event TO node.event` after the `ROUTE` on line 2, \
             found the end of the file"
        );
    }

    #[test]
    fn deep_nesting_is_refused_without_overflowing_the_stack() {
        let deep = "Group { children [\n".repeat(100_000);
        let start = std::time::Instant::now();
        assert_eq!(
            err(&deep),
            format!("line {}: unsupported nesting of nodes deeper than {MAX_DEPTH}", MAX_DEPTH + 2)
        );
        assert!(start.elapsed() < std::time::Duration::from_secs(1));
        // Just within the limit: groups, the shape, its face set and its coordinates.
        let groups = MAX_DEPTH - 3;
        let within = format!(
            "{}{}{}",
            "Group { children [\n".repeat(groups),
            cube_wrl_shape(),
            "] }\n".repeat(groups)
        );
        assert_eq!(ok(&within).faces.len(), 12);
        let over = format!("Group {{ children [ {within} ] }}");
        assert!(
            err(&over).ends_with(&format!("unsupported nesting of nodes deeper than {MAX_DEPTH}"))
        );
        // Instantiating a chain of USEs nests as deep as writing it out.
        let mut chain = format!("DEF D0 {}", cube_wrl_shape());
        for k in 1..200 {
            chain.push_str(&format!("DEF D{k} Transform {{ children USE D{} }}\n", k - 1));
        }
        assert!(
            err(&chain).ends_with(&format!("unsupported nesting of nodes deeper than {MAX_DEPTH}"))
        );
        // Deep brackets inside a skipped prototype cost no recursion.
        let proto = format!(
            "PROTO P [ ] {{ {}{} }}\n{}",
            "[".repeat(100_000),
            "]".repeat(100_000),
            cube_wrl_shape()
        );
        assert_eq!(ok(&proto).faces.len(), 12);
    }

    #[test]
    fn reference_bombs_are_refused() {
        // Each level uses the one below twice: 2^40 triangles if expanded.
        let mut src = String::from(
            "DEF A0 Shape { geometry IndexedFaceSet { coord Coordinate { \
             point [ 0 0 0 1 0 0 0 1 0 ] } coordIndex [ 0 1 2 ] } }\n",
        );
        for k in 1..=40 {
            src.push_str(&format!(
                "DEF A{k} Group {{ children [ USE A{} USE A{} ] }}\n",
                k - 1,
                k - 1
            ));
        }
        let start = std::time::Instant::now();
        let e = err(&src);
        assert!(
            e.contains(
                "unsupported instancing: the file's `USE`s re-read more than 16777216 bytes"
            ),
            "{e}"
        );
        assert!(start.elapsed() < std::time::Duration::from_secs(10));
        // A Switch read before its whichChoice is re-read from the same budget.
        let late = format!("Switch {{ choice [ {} ] whichChoice 0 }}", cube_wrl_shape());
        assert_eq!(ok(&late).faces.len(), 12);
    }

    #[test]
    fn survives_truncation_and_byte_flips() {
        fuzz(cube_wrl().as_bytes(), parse);
        let rich = format!(
            "{HEADER}PROTO P [ field SFString s \"}}\\\"\" ] {{ Group {{ }} }}\n\
             DEF M Material {{ diffuseColor 1 0 0 }}\n\
             DEF T Transform {{ rotation 0 0 1 0.5 scale 2 1 1 center 1 0 0 children [ \
             DEF S Shape {{ appearance Appearance {{ material USE M }} geometry IndexedFaceSet {{ \
             ccw FALSE coord DEF C Coordinate {{ point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0 ] }} \
             coordIndex [ 0, 1, 2, 3, -1, 0, 2, 1 ] }} }} ] }}\n\
             Switch {{ choice [ USE S, Group {{ children USE T }} ] whichChoice 1 }}\n\
             LOD {{ level [ Shape {{ geometry IndexedFaceSet {{ coord USE C \
             coordIndex [ 0 1 3 ] }} }} ] }}\n\
             ROUTE T.a TO S.b\n"
        );
        assert!(parse(rich.as_bytes()).is_ok());
        fuzz(rich.as_bytes(), parse);
    }

    /// Every `.wrl` file under `$DEXNET_WRL_DIR` (KiCad's packages3d library, say) parses into a
    /// valid mesh; skipped when the variable is unset.
    #[test]
    fn every_wrl_under_dexnet_wrl_dir_parses() {
        let Some(dir) = std::env::var_os("DEXNET_WRL_DIR") else {
            return;
        };
        fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
            for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                let path = entry.path();
                if path.is_dir() {
                    walk(&path, out);
                } else if crate::mesh::import::Format::from_path(&path)
                    == Some(crate::mesh::import::Format::Wrl)
                {
                    out.push(path);
                }
            }
        }
        let mut files = Vec::new();
        walk(std::path::Path::new(&dir), &mut files);
        assert!(!files.is_empty(), "no .wrl files under {}", dir.to_string_lossy());
        let failures: Vec<String> = files
            .iter()
            .filter_map(|path| {
                let result = std::fs::read(path)
                    .map_err(|e| e.to_string())
                    .and_then(|bytes| parse(&bytes).map_err(|e| e.to_string()))
                    .and_then(|mesh| check_invariants(&mesh));
                result.err().map(|e| format!("{}: {e}", path.display()))
            })
            .collect();
        assert!(
            failures.is_empty(),
            "{} of {} failed:\n{}",
            failures.len(),
            files.len(),
            failures.join("\n")
        );
    }
}

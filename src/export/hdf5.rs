//! A minimal, deterministic HDF5 writer: groups, contiguous datasets of f64, f32, i64 and u8, and
//! scalar fixed-length UTF-8 strings. Enough for ACRONYM's layout, readable by libhdf5 1.8 and
//! later (h5py, h5dump) and built with cargo alone (no libhdf5).
//!
//! Why not a crate: the pure-Rust `hdf5-pure` reads, writes and edits the whole format, but it
//! is ~125k lines that took over two minutes to build on the 2-core CI machine, for the dozen
//! datasets we write; the subset below is a few hundred lines and deterministic by construction.
//!
//! Byte layout (HDF5 File Format Specification 3.0; all integers little endian, offsets and
//! lengths 8 bytes):
//!
//! ```text
//! 0        superblock version 2 (48 bytes): signature, version 2, sizes 8/8, flags 0, base
//!          address 0, no extension (UNDEF), end-of-file address, root object header address,
//!          Jenkins lookup3 checksum
//! 48       object headers, version 2 ("OHDR", flags 0x02: 4-byte chunk size, no times, no
//!          attribute phase values), depth-first with children in byte order of their names:
//!            group:   Link Info (no fractal heap: links stored compactly), Group Info, and one
//!                     hard Link message per child, in name order
//!            dataset: Dataspace v2 (scalar or simple, no max dims), Datatype v1 (IEEE float /
//!                     2's-complement integer, little endian, or fixed-length null-padded
//!                     UTF-8 string), Fill Value v3 (early allocation, default fill),
//!                     Data Layout v3 (contiguous: address and size; UNDEF address when empty)
//!          each header ends with its lookup3 checksum
//! ...      the datasets' raw data, in the same order, unaligned
//! ```
//!
//! There are no timestamps (the "times stored" header flag is clear), no free space, and the
//! layout depends only on the paths, types, shapes and values, so equal content gives equal bytes.

use std::collections::BTreeMap;
use std::io::{self, Write};

/// Size of offsets and lengths in the file.
const UNDEF: u64 = u64::MAX;
const SUPERBLOCK_LEN: u64 = 48;

/// Element type of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dtype {
    F64,
    F32,
    I64,
    U8,
    /// Fixed-length UTF-8, null-padded, this many bytes.
    Str(usize),
}

impl Dtype {
    /// The Datatype message body.
    fn message(self) -> Vec<u8> {
        let mut m = Vec::with_capacity(20);
        match self {
            Dtype::F64 | Dtype::F32 => {
                let (size, sign, exp_loc, exp_size, mant_size, bias): (u32, u8, u8, u8, u8, u32) =
                    if self == Dtype::F64 {
                        (8, 63, 52, 11, 52, 1023)
                    } else {
                        (4, 31, 23, 8, 23, 127)
                    };
                m.push(0x10 | 1); // version 1, class 1 floating point
                m.extend_from_slice(&[0x20, sign, 0]); // little endian, implied-msb mantissa
                m.extend_from_slice(&size.to_le_bytes());
                m.extend_from_slice(&0u16.to_le_bytes()); // bit offset
                m.extend_from_slice(&((size * 8) as u16).to_le_bytes()); // precision
                m.extend_from_slice(&[exp_loc, exp_size, 0, mant_size]);
                m.extend_from_slice(&bias.to_le_bytes());
            }
            Dtype::I64 | Dtype::U8 => {
                let (size, signed) = if self == Dtype::I64 { (8u32, 0x08) } else { (1, 0) };
                m.push(0x10); // version 1, class 0 fixed point
                m.extend_from_slice(&[signed, 0, 0]); // little endian
                m.extend_from_slice(&size.to_le_bytes());
                m.extend_from_slice(&0u16.to_le_bytes());
                m.extend_from_slice(&((size * 8) as u16).to_le_bytes());
            }
            Dtype::Str(n) => {
                m.push(0x10 | 3); // version 1, class 3 string
                m.extend_from_slice(&[0x01 | 0x10, 0, 0]); // null pad, UTF-8
                m.extend_from_slice(&(n as u32).to_le_bytes());
            }
        }
        m
    }
}

struct Dataset {
    dtype: Dtype,
    /// `None` for a scalar dataspace.
    shape: Option<Vec<u64>>,
    data: Vec<u8>,
}

#[derive(Default)]
struct Group {
    children: BTreeMap<String, Node>,
}

enum Node {
    Group(Group),
    Dataset(Dataset),
}

/// An HDF5 file being assembled in memory; [`H5File::to_bytes`] lays it out.
#[derive(Default)]
pub struct H5File {
    root: Group,
}

impl H5File {
    pub fn new() -> Self {
        Self::default()
    }

    /// Creates the groups along `path` (`a/b/name`) and puts the dataset at its end. Panics on
    /// a path that reuses a dataset's name as a group or twice: paths are the writer's own
    /// constants, not input.
    fn insert(&mut self, path: &str, dataset: Dataset) {
        let mut parts: Vec<&str> = path.split('/').collect();
        let name = parts.pop().expect("dataset path");
        let mut g = &mut self.root;
        for p in parts {
            let node =
                g.children.entry(p.to_owned()).or_insert_with(|| Node::Group(Group::default()));
            g = match node {
                Node::Group(g) => g,
                Node::Dataset(_) => panic!("{p} in {path} is a dataset"),
            };
        }
        assert!(name.len() < 256 && !name.is_empty(), "dataset name {name:?}");
        let old = g.children.insert(name.to_owned(), Node::Dataset(dataset));
        assert!(old.is_none(), "{path} written twice");
    }

    fn array<T: Copy>(
        &mut self,
        path: &str,
        dtype: Dtype,
        shape: &[usize],
        data: &[T],
        put: impl Fn(T, &mut Vec<u8>),
    ) {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "{path}: shape and data disagree");
        let mut bytes = Vec::with_capacity(std::mem::size_of_val(data));
        for &v in data {
            put(v, &mut bytes);
        }
        self.insert(
            path,
            Dataset { dtype, shape: Some(shape.iter().map(|&n| n as u64).collect()), data: bytes },
        );
    }

    pub fn f64(&mut self, path: &str, shape: &[usize], data: &[f64]) {
        self.array(path, Dtype::F64, shape, data, |v, b| b.extend_from_slice(&v.to_le_bytes()));
    }

    pub fn f32(&mut self, path: &str, shape: &[usize], data: &[f32]) {
        self.array(path, Dtype::F32, shape, data, |v, b| b.extend_from_slice(&v.to_le_bytes()));
    }

    pub fn i64(&mut self, path: &str, shape: &[usize], data: &[i64]) {
        self.array(path, Dtype::I64, shape, data, |v, b| b.extend_from_slice(&v.to_le_bytes()));
    }

    pub fn u8(&mut self, path: &str, shape: &[usize], data: &[u8]) {
        self.array(path, Dtype::U8, shape, data, |v, b| b.push(v));
    }

    /// A scalar float64 dataset (h5py: `f[path][()]` is a Python float).
    pub fn scalar_f64(&mut self, path: &str, v: f64) {
        self.insert(
            path,
            Dataset { dtype: Dtype::F64, shape: None, data: v.to_le_bytes().to_vec() },
        );
    }

    /// A scalar fixed-length UTF-8 string dataset (h5py: `f[path][()]` is `bytes`,
    /// `f[path].asstr()[()]` is `str`). An empty string is stored one NUL wide, as HDF5 has no
    /// zero-width strings.
    pub fn string(&mut self, path: &str, s: &str) {
        let mut data = s.as_bytes().to_vec();
        if data.is_empty() {
            data.push(0);
        }
        self.insert(path, Dataset { dtype: Dtype::Str(data.len()), shape: None, data });
    }

    /// Lays the file out: superblock, object headers, raw data.
    pub fn to_bytes(&self) -> Vec<u8> {
        // Pass 1: the object headers' sizes do not depend on addresses, so the nodes' addresses
        // follow from a pre-order walk; data blocks follow all headers in the same order.
        let mut order: Vec<&Node> = Vec::new();
        fn walk<'a>(g: &'a Group, order: &mut Vec<&'a Node>) {
            for child in g.children.values() {
                order.push(child);
                if let Node::Group(cg) = child {
                    walk(cg, order);
                }
            }
        }
        walk(&self.root, &mut order);
        let root_len = header_len(&group_messages_len(&self.root));
        let mut header_addr: Vec<u64> = Vec::with_capacity(order.len());
        let mut at = SUPERBLOCK_LEN + root_len;
        for node in &order {
            header_addr.push(at);
            at += match node {
                Node::Group(g) => header_len(&group_messages_len(g)),
                Node::Dataset(d) => header_len(&dataset_messages_len(d)),
            };
        }
        let mut data_addr: Vec<u64> = Vec::with_capacity(order.len());
        for node in &order {
            data_addr.push(at);
            if let Node::Dataset(d) = node {
                at += d.data.len() as u64;
            }
        }
        let eof = at;
        // Address of each node, looked up by identity while writing links (trees are small).
        let addr_of = |n: &Node| -> u64 {
            let i = order.iter().position(|m| std::ptr::eq(*m, n)).expect("node in order");
            header_addr[i]
        };

        // Pass 2: serialize.
        let mut out = Vec::with_capacity(eof as usize);
        out.extend_from_slice(b"\x89HDF\r\n\x1a\n");
        out.extend_from_slice(&[2, 8, 8, 0]);
        out.extend_from_slice(&0u64.to_le_bytes()); // base address
        out.extend_from_slice(&UNDEF.to_le_bytes()); // superblock extension
        out.extend_from_slice(&eof.to_le_bytes());
        out.extend_from_slice(&SUPERBLOCK_LEN.to_le_bytes()); // root object header
        let sum = lookup3(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        debug_assert_eq!(out.len() as u64, SUPERBLOCK_LEN);

        write_header(&mut out, &group_messages(&self.root, &addr_of));
        for (i, node) in order.iter().enumerate() {
            debug_assert_eq!(out.len() as u64, header_addr[i]);
            match node {
                Node::Group(g) => write_header(&mut out, &group_messages(g, &addr_of)),
                Node::Dataset(d) => write_header(&mut out, &dataset_messages(d, data_addr[i])),
            }
        }
        for node in &order {
            if let Node::Dataset(d) = node {
                out.extend_from_slice(&d.data);
            }
        }
        debug_assert_eq!(out.len() as u64, eof);
        out
    }

    pub fn write(&self, w: &mut impl Write) -> io::Result<()> {
        w.write_all(&self.to_bytes())
    }
}

/// (type, body) of each header message.
type Messages = Vec<(u8, Vec<u8>)>;

const MSG_DATASPACE: u8 = 0x01;
const MSG_LINK_INFO: u8 = 0x02;
const MSG_DATATYPE: u8 = 0x03;
const MSG_FILL_VALUE: u8 = 0x05;
const MSG_LINK: u8 = 0x06;
const MSG_LAYOUT: u8 = 0x08;
const MSG_GROUP_INFO: u8 = 0x0A;

/// Body lengths of a group's messages (addresses are fixed-size, so zero stand-ins do).
fn group_messages_len(g: &Group) -> Vec<usize> {
    group_messages(g, &|_| 0).iter().map(|(_, b)| b.len()).collect()
}

fn dataset_messages_len(d: &Dataset) -> Vec<usize> {
    dataset_messages(d, 0).iter().map(|(_, b)| b.len()).collect()
}

fn group_messages(g: &Group, addr_of: &dyn Fn(&Node) -> u64) -> Messages {
    let mut msgs: Messages = Vec::new();
    // Link Info v0: no creation order; no fractal heap or name index (compact links).
    let mut linfo = vec![0u8, 0];
    linfo.extend_from_slice(&UNDEF.to_le_bytes());
    linfo.extend_from_slice(&UNDEF.to_le_bytes());
    msgs.push((MSG_LINK_INFO, linfo));
    msgs.push((MSG_GROUP_INFO, vec![0, 0]));
    for (name, child) in &g.children {
        // Link v1, hard link, ASCII or UTF-8 name with a one-byte length.
        let mut link = vec![1u8];
        if name.is_ascii() {
            link.push(0);
        } else {
            link.push(0x10);
            link.push(1); // UTF-8
        }
        link.push(name.len() as u8);
        link.extend_from_slice(name.as_bytes());
        link.extend_from_slice(&addr_of(child).to_le_bytes());
        msgs.push((MSG_LINK, link));
    }
    msgs
}

fn dataset_messages(d: &Dataset, data_addr: u64) -> Messages {
    let mut space = vec![2u8];
    match &d.shape {
        None => space.extend_from_slice(&[0, 0, 0]),
        Some(dims) => {
            space.extend_from_slice(&[dims.len() as u8, 0, 1]);
            for n in dims {
                space.extend_from_slice(&n.to_le_bytes());
            }
        }
    }
    // Fill Value v3: allocation time early (1), write time "if set" (2 << 2), default value.
    let fill = vec![3u8, 0x01 | (2 << 2)];
    let mut layout = vec![3u8, 1];
    let addr = if d.data.is_empty() { UNDEF } else { data_addr };
    layout.extend_from_slice(&addr.to_le_bytes());
    layout.extend_from_slice(&(d.data.len() as u64).to_le_bytes());
    vec![
        (MSG_DATASPACE, space),
        (MSG_DATATYPE, d.dtype.message()),
        (MSG_FILL_VALUE, fill),
        (MSG_LAYOUT, layout),
    ]
}

/// Total length of a version 2 object header with messages of these body lengths.
fn header_len(bodies: &[usize]) -> u64 {
    (4 + 1 + 1 + 4 + bodies.iter().map(|b| 4 + b).sum::<usize>() + 4) as u64
}

fn write_header(out: &mut Vec<u8>, msgs: &Messages) {
    let start = out.len();
    let chunk: usize = msgs.iter().map(|(_, b)| 4 + b.len()).sum();
    out.extend_from_slice(b"OHDR");
    out.push(2); // version
    out.push(0x02); // chunk #0 size is 4 bytes; no times, no phase-change values
    out.extend_from_slice(&(chunk as u32).to_le_bytes());
    for (ty, body) in msgs {
        out.push(*ty);
        out.extend_from_slice(&(body.len() as u16).to_le_bytes());
        // Datatype and fill value are constant once written, as libhdf5 marks them.
        out.push(if matches!(*ty, MSG_DATATYPE | MSG_FILL_VALUE) { 0x01 } else { 0 });
        out.extend_from_slice(body);
    }
    let sum = lookup3(&out[start..]);
    out.extend_from_slice(&sum.to_le_bytes());
}

/// Bob Jenkins' lookup3 `hashlittle` with initial value 0, the checksum of HDF5 metadata
/// (`H5_checksum_lookup3`).
pub fn lookup3(key: &[u8]) -> u32 {
    let mut a: u32 = 0xdead_beef_u32.wrapping_add(key.len() as u32);
    let mut b = a;
    let mut c = a;
    let word = |k: &[u8], i: usize| -> u32 {
        let mut w = 0u32;
        for j in 0..4 {
            if let Some(&byte) = k.get(i + j) {
                w |= (byte as u32) << (8 * j);
            }
        }
        w
    };
    let mut k = key;
    while k.len() > 12 {
        a = a.wrapping_add(word(k, 0));
        b = b.wrapping_add(word(k, 4));
        c = c.wrapping_add(word(k, 8));
        // mix(a, b, c)
        a = a.wrapping_sub(c);
        a ^= c.rotate_left(4);
        c = c.wrapping_add(b);
        b = b.wrapping_sub(a);
        b ^= a.rotate_left(6);
        a = a.wrapping_add(c);
        c = c.wrapping_sub(b);
        c ^= b.rotate_left(8);
        b = b.wrapping_add(a);
        a = a.wrapping_sub(c);
        a ^= c.rotate_left(16);
        c = c.wrapping_add(b);
        b = b.wrapping_sub(a);
        b ^= a.rotate_left(19);
        a = a.wrapping_add(c);
        c = c.wrapping_sub(b);
        c ^= b.rotate_left(4);
        b = b.wrapping_add(a);
        k = &k[12..];
    }
    if k.is_empty() {
        return c;
    }
    // The last 1..=12 bytes, zero-extended, as the reference's switch adds them.
    a = a.wrapping_add(word(k, 0));
    b = b.wrapping_add(word(k, 4));
    c = c.wrapping_add(word(k, 8));
    // final(a, b, c)
    c ^= b;
    c = c.wrapping_sub(b.rotate_left(14));
    a ^= c;
    a = a.wrapping_sub(c.rotate_left(11));
    b ^= a;
    b = b.wrapping_sub(a.rotate_left(25));
    c ^= b;
    c = c.wrapping_sub(b.rotate_left(16));
    a ^= c;
    a = a.wrapping_sub(c.rotate_left(4));
    b ^= a;
    b = b.wrapping_sub(a.rotate_left(14));
    c ^= b;
    c = c.wrapping_sub(b.rotate_left(24));
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testdata::{self, bits};

    #[test]
    fn lookup3_known_answers() {
        // From lookup3.c's driver5().
        assert_eq!(lookup3(b""), 0xdead_beef);
        assert_eq!(lookup3(b"Four score and seven years ago"), 0x1777_0551);
    }

    fn sample() -> H5File {
        let mut f = H5File::new();
        f.f64(
            "grasps/transforms",
            &[2, 4, 4],
            &(0..32).map(|i| i as f64 * 0.5 - 3.0).collect::<Vec<_>>(),
        );
        f.i64("grasps/qualities/flex/object_in_gripper", &[2], &[1, 0]);
        f.f64("grasps/qualities/dexnet/pf", &[2], &[0.75, f64::NAN]);
        f.f32("object/grid", &[2, 3], &[1.5, -2.0, 0.0, 1e-30, 3.0, 7.25]);
        f.u8("object/bytes", &[3], &[0, 7, 255]);
        f.f64("object/empty", &[0, 4, 4], &[]);
        f.string("object/file", "meshes/psb/1298.obj");
        f.string("object/ünï", "ü ✓");
        f.string("object/blank", "");
        f.scalar_f64("object/scale", 1.25);
        f
    }

    #[test]
    fn deterministic_and_self_consistent() {
        let a = sample().to_bytes();
        assert_eq!(a, sample().to_bytes());
        assert_eq!(&a[..8], b"\x89HDF\r\n\x1a\n");
        assert_eq!(u64::from_le_bytes(a[28..36].try_into().unwrap()), a.len() as u64);
        assert_eq!(u32::from_le_bytes(a[44..48].try_into().unwrap()), lookup3(&a[..44]));
        assert_eq!(&a[48..52], b"OHDR");
        // Insertion order does not matter: children are laid out by name.
        let mut g = H5File::new();
        g.scalar_f64("b", 2.0);
        g.scalar_f64("a", 1.0);
        let mut h = H5File::new();
        h.scalar_f64("a", 1.0);
        h.scalar_f64("b", 2.0);
        assert_eq!(g.to_bytes(), h.to_bytes());
    }

    #[test]
    fn h5py_reads_what_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.h5");
        std::fs::write(&path, sample().to_bytes()).unwrap();
        let Some(doc) = testdata::check_exports(&["--h5".as_ref(), path.as_os_str()]) else {
            return;
        };
        let d = &doc["h5"][path.to_str().unwrap()];
        let floats =
            |name: &str| d[name]["data"].as_array().unwrap().iter().map(bits).collect::<Vec<f64>>();
        assert_eq!(d["grasps/transforms"]["dtype"], "float64");
        assert_eq!(d["grasps/transforms"]["shape"], serde_json::json!([2, 4, 4]));
        assert_eq!(
            floats("grasps/transforms"),
            (0..32).map(|i| i as f64 * 0.5 - 3.0).collect::<Vec<_>>()
        );
        assert_eq!(d["grasps/qualities/flex/object_in_gripper"]["data"], serde_json::json!([1, 0]));
        assert_eq!(d["grasps/qualities/flex/object_in_gripper"]["dtype"], "int64");
        let pf = floats("grasps/qualities/dexnet/pf");
        assert!(pf[0] == 0.75 && pf[1].is_nan());
        assert_eq!(d["object/grid"]["dtype"], "float32");
        assert_eq!(floats("object/grid"), [1.5f32, -2.0, 0.0, 1e-30, 3.0, 7.25].map(|v| v as f64));
        assert_eq!(d["object/bytes"]["dtype"], "uint8");
        assert_eq!(d["object/bytes"]["data"], serde_json::json!([0, 7, 255]));
        assert_eq!(d["object/empty"]["shape"], serde_json::json!([0, 4, 4]));
        assert_eq!(d["object/file"]["data"], "meshes/psb/1298.obj");
        assert_eq!(d["object/file"]["shape"], serde_json::json!([]));
        assert_eq!(d["object/ünï"]["data"], "ü ✓");
        assert_eq!(d["object/blank"]["data"], "");
        assert_eq!(bits(&d["object/scale"]["data"]), 1.25);
        assert_eq!(d["object/scale"]["shape"], serde_json::json!([]));
    }
}

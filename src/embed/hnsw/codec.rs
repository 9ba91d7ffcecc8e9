//! The byte blob an index is stored as: [`encode`] writes a snapshot, [`decode`] validates a
//! blob and rebuilds the snapshot without touching `hnsw_rs`.
//!
//! # Byte layout (format version 1)
//!
//! All integers and floats are little-endian; offsets in bytes.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `DXHNSW\0\x1a` |
//! | 8 | 4 | format version, u32 ([`FORMAT_VERSION`]) |
//! | 12 | 4 | dimension `d`, u32 |
//! | 16 | 4 | `m`, u32 |
//! | 20 | 4 | `ef_construction`, u32 |
//! | 24 | 4 | `ef_search`, u32 |
//! | 28 | 8 | item count `n`, u64 |
//! | 36 | 4 | entry node, u32 (0 when `n` is 0) |
//! | 40 | 1 | top layer, u8 (the entry node's level) |
//! | 41 | 8n | ids, u64 each, in node order |
//! | | n | levels, u8 each (0..=15) |
//! | | 4dn | vectors, f32, node after node |
//! | | | layer-0 links of every node: u16 count (at most 2m), then count u32 node numbers |
//! | | | for every node with level >= 1, for each layer 1..=level: u16 count (at most m), then count u32 node numbers |
//! | end-32 | 32 | BLAKE3 hash of every preceding byte |
//!
//! Node numbers are insertion order. A link at layer `l` must name another node whose level is at
//! least `l`; ids are unique; vectors are finite. Anything else is [`IndexError::Corrupt`].
//!
//! Version changes: 1 is the first format.

use std::collections::HashMap;

use super::flat::Flat;
use super::params::{
    FORMAT_VERSION, HASH_LEN, HEADER_LEN, IndexError, IndexParams, MAGIC, MAX_ITEMS, NB_LAYERS,
    check_params, corrupt,
};

pub(super) fn encode(flat: &Flat, ids: &[u64], p: &IndexParams) -> Vec<u8> {
    let n = flat.len();
    let links = flat.links0.len() + flat.upper.len();
    let lists = n + flat.up_off.len() - 1;
    let mut out =
        Vec::with_capacity(HEADER_LEN + n * (9 + 4 * flat.dim) + 2 * lists + 4 * links + HASH_LEN);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(flat.dim as u32).to_le_bytes());
    out.extend_from_slice(&(p.m as u32).to_le_bytes());
    out.extend_from_slice(&(p.ef_construction as u32).to_le_bytes());
    out.extend_from_slice(&(p.ef_search as u32).to_le_bytes());
    out.extend_from_slice(&(n as u64).to_le_bytes());
    out.extend_from_slice(&flat.entry.to_le_bytes());
    out.push(flat.top);
    debug_assert_eq!(out.len(), HEADER_LEN);
    for id in ids {
        out.extend_from_slice(&id.to_le_bytes());
    }
    out.extend_from_slice(&flat.levels);
    for x in &flat.vectors {
        out.extend_from_slice(&x.to_le_bytes());
    }
    let push_list = |out: &mut Vec<u8>, l: &[u32]| {
        out.extend_from_slice(&(l.len() as u16).to_le_bytes());
        for x in l {
            out.extend_from_slice(&x.to_le_bytes());
        }
    };
    for i in 0..n as u32 {
        push_list(&mut out, flat.links0(i));
    }
    for i in 0..n as u32 {
        for layer in 1..=flat.levels[i as usize] {
            push_list(&mut out, flat.links_upper(i, layer));
        }
    }
    let hash = blake3::hash(&out);
    out.extend_from_slice(hash.as_bytes());
    out
}

/// A bounds-checked little-endian reader over a blob.
pub(super) struct Reader<'a> {
    pub(super) b: &'a [u8],
    pub(super) pos: usize,
}

impl<'a> Reader<'a> {
    pub(super) fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], IndexError> {
        if self.b.len() - self.pos < n {
            return Err(corrupt(format!("truncated in {what}")));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub(super) fn u8(&mut self, what: &str) -> Result<u8, IndexError> {
        Ok(self.take(1, what)?[0])
    }
    pub(super) fn u16(&mut self, what: &str) -> Result<u16, IndexError> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().expect("2 bytes")))
    }
    pub(super) fn u32(&mut self, what: &str) -> Result<u32, IndexError> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().expect("4 bytes")))
    }
    pub(super) fn u64(&mut self, what: &str) -> Result<u64, IndexError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }
    pub(super) fn remaining(&self) -> usize {
        self.b.len() - self.pos
    }
}

/// What a blob holds: the snapshot, ids by node, node by id, parameters.
pub(super) type Decoded = (Flat, Vec<u64>, HashMap<u64, u32>, IndexParams);

pub(super) fn decode(b: &[u8]) -> Result<Decoded, IndexError> {
    if b.len() < MAGIC.len() + 4 || b[..MAGIC.len()] != MAGIC {
        return Err(corrupt("not an index blob (bad magic)"));
    }
    let version = u32::from_le_bytes(b[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(IndexError::UnsupportedVersion { found: version, supported: FORMAT_VERSION });
    }
    if b.len() < HEADER_LEN + HASH_LEN {
        return Err(corrupt("truncated header"));
    }
    let (body, hash) = b.split_at(b.len() - HASH_LEN);
    if blake3::hash(body).as_bytes() != hash {
        return Err(corrupt("checksum mismatch"));
    }
    // From here on the bytes are as written, unless someone forged the hash: every size is still
    // checked against the blob before it is allocated, and every link before it is stored.
    let mut r = Reader { b: body, pos: 12 };
    let dim = r.u32("header")? as usize;
    let m = r.u32("header")? as usize;
    let ef_construction = r.u32("header")? as usize;
    let ef_search = r.u32("header")? as usize;
    let params = IndexParams { m, ef_construction, ef_search };
    check_params(dim, &params).map_err(|e| corrupt(format!("header: {e}")))?;
    let n64 = r.u64("header")?;
    let entry = r.u32("header")?;
    let top = r.u8("header")?;
    let per_node = 8 + 1 + 4 * dim + 2;
    if n64 > MAX_ITEMS as u64
        || (n64 as usize).checked_mul(per_node).is_none_or(|s| s > r.remaining())
    {
        return Err(corrupt(format!("item count {n64} does not fit the blob")));
    }
    let n = n64 as usize;
    let mut ids = Vec::with_capacity(n);
    let mut nodes = HashMap::with_capacity(n);
    for (i, c) in r.take(8 * n, "ids")?.chunks_exact(8).enumerate() {
        let id = u64::from_le_bytes(c.try_into().expect("8 bytes"));
        if nodes.insert(id, i as u32).is_some() {
            return Err(corrupt(format!("id {id} appears twice")));
        }
        ids.push(id);
    }
    let levels = r.take(n, "levels")?.to_vec();
    if let Some(l) = levels.iter().find(|&&l| l as usize >= NB_LAYERS) {
        return Err(corrupt(format!("level {l} above {}", NB_LAYERS - 1)));
    }
    if n == 0 && (entry != 0 || top != 0) {
        return Err(corrupt("an empty index names an entry node"));
    }
    if n > 0 && levels.get(entry as usize) != Some(&top) {
        return Err(corrupt(format!("entry node {entry} is not on the top layer {top}")));
    }
    if levels.iter().any(|&l| l > top) {
        return Err(corrupt("a node lies above the top layer"));
    }
    let vectors: Vec<f32> = r
        .take(4 * dim * n, "vectors")?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    if let Some(pos) = vectors.iter().position(|x| !x.is_finite()) {
        return Err(corrupt(format!("vector of node {} is not finite", pos / dim)));
    }
    // Appends one list to `out`, checking its length and every node it names.
    let read_list =
        |r: &mut Reader, out: &mut Vec<u32>, i: usize, layer: usize| -> Result<(), IndexError> {
            let cap = if layer == 0 { 2 * m } else { m };
            let c = r.u16("links")? as usize;
            if c > cap {
                return Err(corrupt(format!(
                    "node {i} has {c} links on layer {layer}, more than {cap}"
                )));
            }
            for x in r.take(4 * c, "links")?.chunks_exact(4) {
                let d = u32::from_le_bytes(x.try_into().expect("4 bytes"));
                match levels.get(d as usize) {
                    Some(&l) if d as usize != i && l as usize >= layer => out.push(d),
                    _ => {
                        return Err(corrupt(format!(
                            "node {i} links to invalid node {d} on layer {layer}"
                        )));
                    }
                }
            }
            Ok(())
        };
    let mut off0 = Vec::with_capacity(n + 1);
    off0.push(0);
    let mut links0 = Vec::new();
    for i in 0..n {
        read_list(&mut r, &mut links0, i, 0)?;
        off0.push(links0.len() as u32);
    }
    let mut up_first = vec![0u32; n];
    let mut up_off = vec![0];
    let mut upper = Vec::new();
    for i in 0..n {
        up_first[i] = (up_off.len() - 1) as u32;
        for layer in 1..=levels[i] as usize {
            read_list(&mut r, &mut upper, i, layer)?;
            up_off.push(upper.len() as u32);
        }
    }
    if r.remaining() != 0 {
        return Err(corrupt(format!("{} unexpected bytes after the links", r.remaining())));
    }
    let flat = Flat { dim, m, vectors, levels, off0, links0, up_first, up_off, upper, entry, top };
    Ok((flat, ids, nodes, params))
}

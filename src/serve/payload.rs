//! The viewer's binary answers (`/api/mesh`, `/api/grasps`, `/api/sdf`): named little-endian
//! arrays that a page reads as typed arrays without parsing numbers.
//!
//! Layout: the 8 bytes `DXNARR01`; a `u32` header length `H`; `H` bytes of UTF-8 JSON
//! `{"arrays": [{"name", "dtype", "shape", "offset"}], ...}` (dtype `f32`, `i32`, `u32` or `u8`;
//! `offset` in bytes from the data start); zero padding to a multiple of 8; the data, each array
//! starting at a multiple of 8. Other header fields describe the answer (the README lists them).

use serde_json::{Value, json};

/// The first eight bytes of every payload.
pub const MAGIC: &[u8; 8] = b"DXNARR01";

/// A payload being assembled.
#[derive(Default)]
pub struct Payload {
    arrays: Vec<Value>,
    data: Vec<u8>,
}

/// A scalar type a payload can carry.
pub trait Dtype: Copy {
    const NAME: &'static str;
    fn put(self, out: &mut Vec<u8>);
}

macro_rules! dtype {
    ($t:ty, $name:literal) => {
        impl Dtype for $t {
            const NAME: &'static str = $name;
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    };
}
dtype!(f32, "f32");
dtype!(i32, "i32");
dtype!(u32, "u32");
dtype!(u8, "u8");

impl Payload {
    /// Adds the array `name` of `shape` (row-major) from `values`.
    pub fn push<T: Dtype>(
        &mut self,
        name: &str,
        shape: &[usize],
        values: impl IntoIterator<Item = T>,
    ) {
        while !self.data.len().is_multiple_of(8) {
            self.data.push(0);
        }
        let offset = self.data.len();
        for v in values {
            v.put(&mut self.data);
        }
        self.arrays.push(json!({"name": name, "dtype": T::NAME, "shape": shape, "offset": offset}));
    }

    /// The bytes, with `meta`'s fields beside `arrays` in the header.
    pub fn finish(self, meta: Value) -> Vec<u8> {
        let mut header = match meta {
            Value::Object(m) => m,
            _ => serde_json::Map::new(),
        };
        header.insert("arrays".into(), Value::Array(self.arrays));
        let head = Value::Object(header).to_string().into_bytes();
        let mut out = Vec::with_capacity(16 + head.len() + self.data.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(head.len() as u32).to_le_bytes());
        out.extend_from_slice(&head);
        while !out.len().is_multiple_of(8) {
            out.push(0);
        }
        out.extend_from_slice(&self.data);
        out
    }
}

/// Each array's name and little-endian bytes.
pub type Arrays = Vec<(String, Vec<u8>)>;

/// Reads a payload back: its header and each array's bytes (for tests and scripts in Rust).
pub fn parse(bytes: &[u8]) -> Option<(Value, Arrays)> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return None;
    }
    let h = u32::from_le_bytes(bytes[8..12].try_into().ok()?) as usize;
    let head: Value = serde_json::from_slice(bytes.get(12..12 + h)?).ok()?;
    let start = (12 + h).div_ceil(8) * 8;
    let mut out = Vec::new();
    for a in head["arrays"].as_array()? {
        let n: usize =
            a["shape"].as_array()?.iter().map(|d| d.as_u64().unwrap_or(0) as usize).product();
        let size = if a["dtype"] == "u8" { 1 } else { 4 };
        let off = start + a["offset"].as_u64()? as usize;
        out.push((a["name"].as_str()?.to_string(), bytes.get(off..off + n * size)?.to_vec()));
    }
    Some((head, out))
}

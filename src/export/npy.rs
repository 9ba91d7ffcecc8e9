//! The `.npy` array encoding (NumPy format 1.0) and a stored (uncompressed) zip writer, the two
//! halves of an `.npz`. Shared by the npz and graspnet exporters.
//!
//! An `.npy` file is the magic `\x93NUMPY`, the version `1 0`, a little-endian u16 header length,
//! and an ASCII header that is a Python dict literal, written exactly as `numpy.save` writes it
//! (keys sorted, 21 - len(repr(shape[0])) spaces of growth room, space padding and a newline so
//! that the data starts on a 64-byte boundary), followed by the elements in C order, little
//! endian. So an array written here is byte-identical to `numpy.save` of the same array.
//!
//! The zip writer stores each entry uncompressed with a fixed DOS timestamp (1980-01-01 00:00),
//! no extra attributes and entries in the order added, so the same arrays give the same bytes.
//! Sizes or offsets past 4 GiB, and more than 65535 entries, switch on the Zip64 records that
//! Python's `zipfile` (and so `numpy.load`) reads.

use std::io::{self, Write};

/// An element type with its NumPy `descr` and little-endian encoding.
pub trait Element: Copy {
    const DESCR: &'static str;
    /// Encodes `data` into `out`, which holds exactly `data.len() * size_of::<Self>()` bytes.
    fn encode(data: &[Self], out: &mut [u8]);
}

macro_rules! element {
    ($t:ty, $descr:literal) => {
        impl Element for $t {
            const DESCR: &'static str = $descr;
            #[inline]
            fn encode(data: &[Self], out: &mut [u8]) {
                for (o, v) in out.chunks_exact_mut(size_of::<$t>()).zip(data) {
                    o.copy_from_slice(&v.to_le_bytes());
                }
            }
        }
    };
}
element!(f64, "<f8");
element!(f32, "<f4");
element!(i64, "<i8");
element!(u8, "|u1");

/// NumPy's `bool` (`|b1`): one byte, 0 or 1.
impl Element for bool {
    const DESCR: &'static str = "|b1";
    #[inline]
    fn encode(data: &[Self], out: &mut [u8]) {
        for (o, v) in out.iter_mut().zip(data) {
            *o = u8::from(*v);
        }
    }
}

/// The `.npy` header for an array of `descr` elements with `shape` (empty for a 0-d array),
/// byte-identical to NumPy's.
pub fn header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let shape_repr = match shape {
        [] => "()".to_owned(),
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut dict =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_repr}, }}");
    if let Some(first) = shape.first() {
        // NumPy leaves room to rewrite the first dimension in place (GROWTH_AXIS_MAX_DIGITS).
        dict.extend(std::iter::repeat_n(' ', 21usize.saturating_sub(first.to_string().len())));
    }
    let hlen = dict.len() + 1; // the final newline
    let pad = 64 - (6 + 2 + 2 + hlen) % 64;
    let total = hlen + pad;
    // Our dicts are a few hundred bytes at most: format 1.0's u16 length always suffices.
    let total16 = u16::try_from(total).expect("npy header fits format 1.0");
    let mut out = Vec::with_capacity(10 + total);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&total16.to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.extend(std::iter::repeat_n(b' ', pad));
    out.push(b'\n');
    out
}

/// A whole `.npy` file: header and elements. `data.len()` must be the product of `shape`.
pub fn array<T: Element>(shape: &[usize], data: &[T]) -> Vec<u8> {
    debug_assert_eq!(shape.iter().product::<usize>(), data.len());
    let mut out = header(T::DESCR, shape);
    let start = out.len();
    out.resize(start + std::mem::size_of_val(data), 0);
    T::encode(data, &mut out[start..]);
    out
}

/// A 1-d array of unicode strings (`<U{n}`, UTF-32LE code points, NUL-padded to the longest,
/// at least one character wide as NumPy makes `np.array([], str)`).
pub fn unicode_array<S: AsRef<str>>(strings: &[S]) -> Vec<u8> {
    let width = strings.iter().map(|s| s.as_ref().chars().count()).max().unwrap_or(0).max(1);
    let mut out = header(&format!("<U{width}"), &[strings.len()]);
    out.reserve(strings.len() * width * 4);
    for s in strings {
        let mut n = 0;
        for c in s.as_ref().chars() {
            out.extend_from_slice(&(c as u32).to_le_bytes());
            n += 1;
        }
        out.extend(std::iter::repeat_n(0u8, (width - n) * 4));
    }
    out
}

/// Continues a CRC-32 (IEEE, as zip uses) over `data`; start with 0.
pub fn crc32(crc: u32, data: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new_with_initial(crc);
    h.update(data);
    h.finalize()
}

// ---------------------------------------------------------------------------------------------
// Stored zip.

/// Bytes encoded at a time by [`ZipWriter::add_array`].
const ENCODE_CHUNK: usize = 1 << 18;

/// DOS date of 1980-01-01 (day 1, month 1, year 0 since 1980); the time field is 00:00:00.
const DOS_DATE: u16 = (1 << 5) | 1;
const U32_MAX: u64 = 0xFFFF_FFFF;

struct CentralEntry {
    name: String,
    crc: u32,
    size: u64,
    offset: u64,
}

/// Writes a zip archive of stored entries to `w`, streaming: each entry is written when added.
pub struct ZipWriter<W: Write> {
    w: W,
    offset: u64,
    entries: Vec<CentralEntry>,
    /// Tests set this to exercise the Zip64 records without writing 4 GiB.
    force_zip64: bool,
}

impl<W: Write> ZipWriter<W> {
    pub fn new(w: W) -> Self {
        ZipWriter { w, offset: 0, entries: Vec::new(), force_zip64: false }
    }

    #[cfg(test)]
    pub(crate) fn forcing_zip64(mut self) -> Self {
        self.force_zip64 = true;
        self
    }

    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.w.write_all(bytes)?;
        self.offset += bytes.len() as u64;
        Ok(())
    }

    /// Adds the entry `name` whose content is the concatenation of `parts`.
    pub fn add(&mut self, name: &str, parts: &[&[u8]]) -> io::Result<()> {
        let size: u64 = parts.iter().map(|p| p.len() as u64).sum();
        let crc = parts.iter().fold(0, |c, p| crc32(c, p));
        self.local_header(name, size, crc)?;
        for p in parts {
            self.put(p)?;
        }
        Ok(())
    }

    /// Adds the entry `name` holding the `.npy` of `data` with `shape`, encoding it in chunks
    /// (twice: once for the checksum the header needs first, once to write) rather than
    /// building the whole file in memory.
    pub fn add_array<T: Element>(
        &mut self,
        name: &str,
        shape: &[usize],
        data: &[T],
    ) -> io::Result<()> {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        let head = header(T::DESCR, shape);
        let per_chunk = ENCODE_CHUNK / size_of::<T>();
        let mut buf = vec![0u8; per_chunk.min(data.len()) * size_of::<T>()];
        let mut crc = crc32(0, &head);
        for chunk in data.chunks(per_chunk) {
            let out = &mut buf[..std::mem::size_of_val(chunk)];
            T::encode(chunk, out);
            crc = crc32(crc, out);
        }
        let size = (head.len() + std::mem::size_of_val(data)) as u64;
        self.local_header(name, size, crc)?;
        self.put(&head)?;
        for chunk in data.chunks(per_chunk) {
            let out = &mut buf[..std::mem::size_of_val(chunk)];
            T::encode(chunk, out);
            self.w.write_all(out)?;
            self.offset += out.len() as u64;
        }
        Ok(())
    }

    fn local_header(&mut self, name: &str, size: u64, crc: u32) -> io::Result<()> {
        let offset = self.offset;
        let zip64 = self.force_zip64 || size >= U32_MAX;
        let mut h = Vec::with_capacity(30 + name.len() + 20);
        h.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        h.extend_from_slice(&(if zip64 { 45u16 } else { 20u16 }).to_le_bytes()); // version needed
        h.extend_from_slice(&utf8_flag(name).to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes()); // stored
        h.extend_from_slice(&0u16.to_le_bytes()); // time 00:00:00
        h.extend_from_slice(&DOS_DATE.to_le_bytes());
        h.extend_from_slice(&crc.to_le_bytes());
        let small = if zip64 { 0xFFFF_FFFFu32 } else { size as u32 };
        h.extend_from_slice(&small.to_le_bytes()); // compressed size
        h.extend_from_slice(&small.to_le_bytes()); // uncompressed size
        h.extend_from_slice(&(name.len() as u16).to_le_bytes());
        h.extend_from_slice(&(if zip64 { 20u16 } else { 0u16 }).to_le_bytes());
        h.extend_from_slice(name.as_bytes());
        if zip64 {
            h.extend_from_slice(&0x0001u16.to_le_bytes());
            h.extend_from_slice(&16u16.to_le_bytes());
            h.extend_from_slice(&size.to_le_bytes()); // uncompressed
            h.extend_from_slice(&size.to_le_bytes()); // compressed
        }
        self.put(&h)?;
        self.entries.push(CentralEntry { name: name.to_owned(), crc, size, offset });
        Ok(())
    }

    /// Writes the central directory and returns the underlying writer.
    pub fn finish(mut self) -> io::Result<W> {
        let cd_start = self.offset;
        let entries = std::mem::take(&mut self.entries);
        for e in &entries {
            let big_size = self.force_zip64 || e.size >= U32_MAX;
            let big_offset = self.force_zip64 || e.offset >= U32_MAX;
            let mut extra = Vec::new();
            if big_size {
                extra.extend_from_slice(&e.size.to_le_bytes());
                extra.extend_from_slice(&e.size.to_le_bytes());
            }
            if big_offset {
                extra.extend_from_slice(&e.offset.to_le_bytes());
            }
            let zip64 = !extra.is_empty();
            let version: u16 = if zip64 { 45 } else { 20 };
            let mut h = Vec::with_capacity(46 + e.name.len() + 28);
            h.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
            h.extend_from_slice(&version.to_le_bytes()); // made by (MS-DOS host)
            h.extend_from_slice(&version.to_le_bytes()); // needed
            h.extend_from_slice(&utf8_flag(&e.name).to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes());
            h.extend_from_slice(&DOS_DATE.to_le_bytes());
            h.extend_from_slice(&e.crc.to_le_bytes());
            let size32 = if big_size { 0xFFFF_FFFF } else { e.size as u32 };
            h.extend_from_slice(&size32.to_le_bytes());
            h.extend_from_slice(&size32.to_le_bytes());
            h.extend_from_slice(&(e.name.len() as u16).to_le_bytes());
            let extra_len = if zip64 { 4 + extra.len() } else { 0 };
            h.extend_from_slice(&(extra_len as u16).to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes()); // comment
            h.extend_from_slice(&0u16.to_le_bytes()); // disk
            h.extend_from_slice(&0u16.to_le_bytes()); // internal attributes
            h.extend_from_slice(&0u32.to_le_bytes()); // external attributes
            let off32 = if big_offset { 0xFFFF_FFFF } else { e.offset as u32 };
            h.extend_from_slice(&off32.to_le_bytes());
            h.extend_from_slice(e.name.as_bytes());
            if zip64 {
                h.extend_from_slice(&0x0001u16.to_le_bytes());
                h.extend_from_slice(&(extra.len() as u16).to_le_bytes());
                h.extend_from_slice(&extra);
            }
            self.put(&h)?;
        }
        let cd_size = self.offset - cd_start;
        let count = entries.len() as u64;
        let zip64 = self.force_zip64 || count > 0xFFFF || cd_size >= U32_MAX || cd_start >= U32_MAX;
        let mut t = Vec::with_capacity(98);
        if zip64 {
            let record = self.offset;
            t.extend_from_slice(&0x0606_4b50u32.to_le_bytes());
            t.extend_from_slice(&44u64.to_le_bytes());
            t.extend_from_slice(&45u16.to_le_bytes());
            t.extend_from_slice(&45u16.to_le_bytes());
            t.extend_from_slice(&0u32.to_le_bytes());
            t.extend_from_slice(&0u32.to_le_bytes());
            t.extend_from_slice(&count.to_le_bytes());
            t.extend_from_slice(&count.to_le_bytes());
            t.extend_from_slice(&cd_size.to_le_bytes());
            t.extend_from_slice(&cd_start.to_le_bytes());
            t.extend_from_slice(&0x0706_4b50u32.to_le_bytes());
            t.extend_from_slice(&0u32.to_le_bytes());
            t.extend_from_slice(&record.to_le_bytes());
            t.extend_from_slice(&1u32.to_le_bytes());
        }
        let count16 = if zip64 { 0xFFFF } else { count as u16 };
        let clamp = |v: u64| if zip64 { 0xFFFF_FFFF } else { v as u32 };
        t.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
        t.extend_from_slice(&0u16.to_le_bytes());
        t.extend_from_slice(&0u16.to_le_bytes());
        t.extend_from_slice(&count16.to_le_bytes());
        t.extend_from_slice(&count16.to_le_bytes());
        t.extend_from_slice(&clamp(cd_size).to_le_bytes());
        t.extend_from_slice(&clamp(cd_start).to_le_bytes());
        t.extend_from_slice(&0u16.to_le_bytes());
        self.put(&t)?;
        self.w.flush()?;
        Ok(self.w)
    }
}

/// General-purpose flag bit 11 says the name is UTF-8; ASCII names leave it clear.
fn utf8_flag(name: &str) -> u16 {
    if name.is_ascii() { 0 } else { 1 << 11 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_match_numpy_exactly() {
        // The bytes numpy 2.x's `np.save` writes for these shapes.
        let h = header("<f8", &[3, 4]);
        let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }";
        let mut want = b"\x93NUMPY\x01\x00v\x00".to_vec();
        want.extend_from_slice(dict.as_bytes());
        want.resize(127, b' ');
        want.push(b'\n');
        assert_eq!(h, want);
        assert_eq!(h.len() % 64, 0);
        let scalar = header("<f8", &[]);
        assert!(scalar.starts_with(
            b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (), }  "
        ));
        assert_eq!(scalar.len(), 128);
        let s = unicode_array(&["ab", "c"]);
        assert!(s.starts_with(
            b"\x93NUMPY\x01\x00v\x00{'descr': '<U2', 'fortran_order': False, 'shape': (2,), }"
        ));
        assert_eq!(&s[128..], &[b'a', 0, 0, 0, b'b', 0, 0, 0, b'c', 0, 0, 0, 0, 0, 0, 0]);
        // A shape whose first dimension has 21+ digits gets no growth room, but stays aligned.
        let big = header("<i8", &[usize::MAX, 2]);
        assert_eq!(big.len() % 64, 0);
        assert_eq!(*big.last().unwrap(), b'\n');
    }

    #[test]
    fn arrays_are_little_endian_c_order() {
        let a = array(&[2], &[1.0f64, -2.0]);
        assert_eq!(&a[128..136], &1.0f64.to_le_bytes());
        assert_eq!(&a[136..], &(-2.0f64).to_le_bytes());
        let e = unicode_array::<&str>(&[]);
        assert!(e.starts_with(
            b"\x93NUMPY\x01\x00v\x00{'descr': '<U1', 'fortran_order': False, 'shape': (0,), }"
        ));
    }

    #[test]
    fn crc32_known_answers() {
        assert_eq!(crc32(0, b""), 0);
        assert_eq!(crc32(0, b"123456789"), 0xCBF4_3926);
        let long: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
        let split = crc32(crc32(0, &long[..333]), &long[333..]);
        assert_eq!(split, crc32(0, &long));
        // Bitwise reference.
        let mut c = !0u32;
        for &b in &long {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        assert_eq!(!c, crc32(0, &long));
    }

    fn zip_bytes(force64: bool) -> Vec<u8> {
        let mut z = ZipWriter::new(Vec::new());
        if force64 {
            z = z.forcing_zip64();
        }
        z.add("a.npy", &[&array(&[3], &[1i64, 2, 3])]).unwrap();
        z.add_array("c.npy", &[2, 2], &[1.0f64, 2.0, 3.0, 4.0]).unwrap();
        let h = header("<f4", &[2]);
        z.add("b.npy", &[&h, &1.5f32.to_le_bytes(), &2.5f32.to_le_bytes()]).unwrap();
        z.finish().unwrap()
    }

    #[test]
    fn zip_is_deterministic_and_well_formed() {
        let a = zip_bytes(false);
        assert_eq!(a, zip_bytes(false));
        assert_eq!(&a[..4], b"PK\x03\x04");
        assert_eq!(&a[10..14], &[0, 0, 0x21, 0]); // 00:00, 1980-01-01
        let eocd = &a[a.len() - 22..];
        assert_eq!(&eocd[..4], b"PK\x05\x06");
        assert_eq!(u16::from_le_bytes([eocd[10], eocd[11]]), 3);
        let z64 = zip_bytes(true);
        assert_eq!(z64, zip_bytes(true));
        assert_eq!(&z64[z64.len() - 22 - 20..z64.len() - 22 - 16], b"PK\x06\x07");
    }

    #[test]
    fn chunked_arrays_equal_whole_ones() {
        let data: Vec<f64> = (0..100_003).map(|i| i as f64 / 7.0).collect();
        let mut a = ZipWriter::new(Vec::new());
        a.add_array("x.npy", &[data.len()], &data).unwrap();
        let mut b = ZipWriter::new(Vec::new());
        b.add("x.npy", &[&array(&[data.len()], &data)]).unwrap();
        assert_eq!(a.finish().unwrap(), b.finish().unwrap());
    }

    #[test]
    fn numpy_loads_both_zip_flavours() {
        let dir = tempfile::tempdir().unwrap();
        let p32 = dir.path().join("plain.npz");
        let p64 = dir.path().join("zip64.npz");
        std::fs::write(&p32, zip_bytes(false)).unwrap();
        std::fs::write(&p64, zip_bytes(true)).unwrap();
        let Some(doc) = crate::export::testdata::check_exports(&[
            "--npz".as_ref(),
            p32.as_os_str(),
            "--npz".as_ref(),
            p64.as_os_str(),
        ]) else {
            return;
        };
        for p in [&p32, &p64] {
            let arrays = &doc["npz"][p.to_str().unwrap()];
            assert_eq!(arrays["a"]["dtype"], "int64");
            assert_eq!(arrays["a"]["data"], serde_json::json!([1, 2, 3]));
            assert_eq!(arrays["b"]["dtype"], "float32");
            let b: Vec<f64> = arrays["b"]["data"]
                .as_array()
                .unwrap()
                .iter()
                .map(crate::export::testdata::bits)
                .collect();
            assert_eq!(b, [1.5, 2.5]);
            let c: Vec<f64> = arrays["c"]["data"]
                .as_array()
                .unwrap()
                .iter()
                .map(crate::export::testdata::bits)
                .collect();
            assert_eq!(
                (arrays["c"]["shape"].clone(), c),
                (serde_json::json!([2, 2]), vec![1.0, 2.0, 3.0, 4.0])
            );
        }
    }
}

//! Grid files for other tools: numpy `.npy` and SDFGen's text `.sdf` (the format Dex-Net 1.0's
//! `sdf_file.py` reads), with readers for both so tests can round-trip.
//!
//! **`.npy`** (numpy format 1.0): the 6 bytes `\x93NUMPY`, version bytes `1 0`, a little-endian
//! `u16` header length, then the ASCII header
//! `{'descr': '<f4', 'fortran_order': False, 'shape': (D, D, D), }` padded with spaces and ended
//! by `\n` so the data starts at a multiple of 64 bytes, then `D^3` little-endian `f32` in C
//! order (`[i][j][k]`, `k` fastest). The frame (origin, voxel size) is not stored.
//!
//! **`.sdf`** (SDFGen): line 1 `nx ny nz`, line 2 the origin `ox oy oz` (the centre of voxel
//! `(0, 0, 0)`), line 3 the voxel size, then one value per line with `i` (x) fastest, then `j`,
//! then `k`. Numbers are written in Rust's shortest round-trip form.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::path::Path;

use super::SdfGrid;

const NPY_MAGIC: &[u8; 6] = b"\x93NUMPY";
/// numpy aligns the data of a `.npy` file to this many bytes.
const NPY_ALIGN: usize = 64;

fn npy_header(dim: u32) -> Vec<u8> {
    let dict =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({dim}, {dim}, {dim}), }}");
    let unpadded = NPY_MAGIC.len() + 2 + 2 + dict.len() + 1;
    let pad = (NPY_ALIGN - unpadded % NPY_ALIGN) % NPY_ALIGN;
    let mut text = dict.into_bytes();
    text.extend(std::iter::repeat_n(b' ', pad));
    text.push(b'\n');
    let mut out = Vec::with_capacity(10 + text.len());
    out.extend_from_slice(NPY_MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(text.len() as u16).to_le_bytes());
    out.extend_from_slice(&text);
    out
}

/// Writes the values as a float32 `(dim, dim, dim)` `.npy`.
pub fn write_npy(grid: &SdfGrid, w: &mut impl Write) -> io::Result<()> {
    w.write_all(&npy_header(grid.dim))?;
    let mut buf = Vec::with_capacity(4 * 4096);
    for chunk in grid.values.chunks(4096) {
        buf.clear();
        for v in chunk {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

/// [`write_npy`] to a new file at `path`.
pub fn write_npy_path(grid: &SdfGrid, path: impl AsRef<Path>) -> io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write_npy(grid, &mut w)?;
    w.flush()
}

/// Writes the grid in SDFGen's text format.
pub fn write_sdf(grid: &SdfGrid, w: &mut impl Write) -> io::Result<()> {
    let d = grid.dim as usize;
    let [ox, oy, oz] = grid.origin;
    writeln!(w, "{d} {d} {d}")?;
    writeln!(w, "{ox} {oy} {oz}")?;
    writeln!(w, "{}", grid.voxel_size)?;
    for k in 0..d {
        for j in 0..d {
            for i in 0..d {
                writeln!(w, "{}", grid.values[(i * d + j) * d + k])?;
            }
        }
    }
    Ok(())
}

/// [`write_sdf`] to a new file at `path`.
pub fn write_sdf_path(grid: &SdfGrid, path: impl AsRef<Path>) -> io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write_sdf(grid, &mut w)?;
    w.flush()
}

fn bad(msg: impl Into<String>) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg.into())
}

/// Reads a cubic float32 C-order `.npy` as written by [`write_npy`] (or numpy): the values and
/// the dimension.
pub fn read_npy(r: &mut impl Read) -> io::Result<(u32, Vec<f32>)> {
    let mut pre = [0u8; 10];
    r.read_exact(&mut pre)?;
    if &pre[..6] != NPY_MAGIC || pre[6] != 1 {
        return Err(bad("not a version 1 .npy file"));
    }
    let len = u16::from_le_bytes([pre[8], pre[9]]) as usize;
    let mut header = vec![0u8; len];
    r.read_exact(&mut header)?;
    let header = String::from_utf8(header).map_err(|_| bad("npy header is not text"))?;
    if !header.contains("'descr': '<f4'") || !header.contains("'fortran_order': False") {
        return Err(bad("npy array is not little-endian float32 in C order"));
    }
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("npy header has no shape"))?;
    let dims: Vec<u32> = shape
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| bad("npy shape is not a list of integers")))
        .collect::<io::Result<_>>()?;
    if dims.len() != 3 || dims[0] != dims[1] || dims[1] != dims[2] {
        return Err(bad(format!("npy shape {dims:?} is not cubic")));
    }
    let n = (dims[0] as usize).pow(3);
    let mut bytes = vec![0u8; 4 * n];
    r.read_exact(&mut bytes)?;
    let values =
        bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    Ok((dims[0], values))
}

/// Reads SDFGen's text format (cubic grids only).
pub fn read_sdf(r: impl Read) -> io::Result<SdfGrid> {
    let mut lines = BufReader::new(r).lines();
    let mut next =
        || -> io::Result<String> { lines.next().ok_or_else(|| bad("sdf file ends early"))? };
    let dims: Vec<u32> = next()?
        .split_whitespace()
        .map(|s| s.parse().map_err(|_| bad("sdf dimensions are not integers")))
        .collect::<io::Result<_>>()?;
    if dims.len() != 3 || dims[0] != dims[1] || dims[1] != dims[2] {
        return Err(bad(format!("sdf dimensions {dims:?} are not cubic")));
    }
    let origin: Vec<f64> = next()?
        .split_whitespace()
        .map(|s| s.parse().map_err(|_| bad("sdf origin is not three numbers")))
        .collect::<io::Result<_>>()?;
    if origin.len() != 3 {
        return Err(bad("sdf origin is not three numbers"));
    }
    let voxel_size: f64 =
        next()?.trim().parse().map_err(|_| bad("sdf voxel size is not a number"))?;
    let d = dims[0] as usize;
    let mut values = vec![0.0f32; d * d * d];
    for k in 0..d {
        for j in 0..d {
            for i in 0..d {
                values[(i * d + j) * d + k] =
                    next()?.trim().parse().map_err(|_| bad("sdf value is not a number"))?;
            }
        }
    }
    Ok(SdfGrid { dim: dims[0], origin: [origin[0], origin[1], origin[2]], voxel_size, values })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> SdfGrid {
        let d = 5usize;
        let values = (0..d * d * d).map(|n| n as f32 * 0.25 - 7.0 + 1e-3).collect();
        SdfGrid { dim: 5, origin: [-0.1, 0.2, 1e-3], voxel_size: 0.0125, values }
    }

    #[test]
    fn npy_header_is_numpy_v1() {
        let mut out = Vec::new();
        write_npy(&grid(), &mut out).unwrap();
        assert_eq!(&out[..8], b"\x93NUMPY\x01\x00");
        let hl = u16::from_le_bytes([out[8], out[9]]) as usize;
        assert_eq!((10 + hl) % 64, 0);
        let header = std::str::from_utf8(&out[10..10 + hl]).unwrap();
        assert!(
            header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (5, 5, 5), }")
        );
        assert!(header.ends_with(" \n"));
        assert_eq!(out.len(), 10 + hl + 4 * 125);
        // Value (0, 0, 1) follows value (0, 0, 0): C order.
        let v1 = f32::from_le_bytes(out[10 + hl + 4..10 + hl + 8].try_into().unwrap());
        assert_eq!(v1, grid().values[1]);
        let (dim, values) = read_npy(&mut &out[..]).unwrap();
        assert_eq!((dim, values), (5, grid().values));
        assert!(read_npy(&mut &b"not numpy at all"[..]).is_err());
    }

    #[test]
    fn sdf_text_round_trip_and_order() {
        let g = grid();
        let mut out = Vec::new();
        write_sdf(&g, &mut out).unwrap();
        let text = String::from_utf8(out.clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "5 5 5");
        assert_eq!(lines[1], "-0.1 0.2 0.001");
        assert_eq!(lines[2], "0.0125");
        // The fourth value line is voxel (i=1, j=0, k=0): x fastest.
        assert_eq!(lines[4].parse::<f32>().unwrap(), g.at(1, 0, 0));
        assert_eq!(lines.len(), 3 + 125);
        assert_eq!(read_sdf(&out[..]).unwrap(), g);
        assert!(read_sdf(&b"5 5\n"[..]).is_err());
        assert!(read_sdf(&b"2 2 2\n0 0 0\n1\n1\n"[..]).is_err());
    }

    #[test]
    fn path_helpers_write_files() {
        let dir = std::env::temp_dir().join(format!("dexnet-sdf-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = grid();
        write_npy_path(&g, dir.join("g.npy")).unwrap();
        write_sdf_path(&g, dir.join("g.sdf")).unwrap();
        let (_, v) = read_npy(&mut File::open(dir.join("g.npy")).unwrap()).unwrap();
        assert_eq!(v, g.values);
        assert_eq!(read_sdf(File::open(dir.join("g.sdf")).unwrap()).unwrap(), g);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

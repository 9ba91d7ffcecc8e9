//! The compact grid encoding of schema v2 (`schema/v2.md`, "SdfRecord"): signed distances
//! quantised to 1/64 voxel within [`NEAR_BAND`] voxels of the surface and to half voxels
//! farther out, as one companded i16 code; delta-coded along each `k` row, zigzagged, split into
//! a low-byte and a high-byte plane, and compressed as one zstd frame (level [`ZSTD_LEVEL`]).
//!
//! Guarantees, against the f32 grid it was made from: within [`NEAR_BAND`] voxels of the surface
//! a value differs by at most 1/128 voxel, farther out by at most 1/4 voxel, and no value changes
//! sign (one within 1/128 voxel of zero may become zero). The fine near band matters for more
//! than the distances: contact normals are the grid's gradient, and at 1/16-voxel steps their
//! noise moved the P_F of 1% of grasps on the shared YCB boxes beyond 3 standard errors
//! (`cargo bench --bench label`). `benches/encodings.rs` compares this with the other encodings
//! tried.
//!
//! Decoding rebuilds the full `dim^3` f32 grid (about 2 ms for 100^3 on one core), so queries run
//! on an aligned slice exactly as on a freshly computed grid.

use thiserror::Error;

/// Values within this many voxels of the surface keep [`NEAR_STEPS`] steps per voxel.
pub const NEAR_BAND: f32 = 4.0;
/// Quantisation steps per voxel near the surface.
pub const NEAR_STEPS: f32 = 64.0;
/// The largest near code, `NEAR_BAND * NEAR_STEPS`; beyond it a code step is half a voxel.
const NEAR_CODES: f32 = NEAR_BAND * NEAR_STEPS;
/// Steps per voxel far from the surface.
const FAR_STEPS: f32 = 2.0;
/// zstd level of the frame (readers accept any): level 9 stores a 100^3 grid in about 150 KB
/// against 186 KB at level 3 for 32 ms of encoding against 5; level 19 would reach 113 KB but
/// takes 0.7 s, more than computing the grid (`cargo bench --bench encodings`).
pub const ZSTD_LEVEL: i32 = 9;

/// A stored grid that does not decode.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum CompactError {
    #[error("compressed grid does not decompress: {0}")]
    Decompress(String),
    #[error("compressed grid holds {found} bytes where a {dim}^3 grid needs {want}")]
    Length { found: usize, dim: u32, want: usize },
    #[error("grid dimension {0} is out of range")]
    Dim(u32),
}

/// The code of one value (`inv_h` = 1 / voxel size): `round(64 u)` for `|u| <= 4` voxels, else
/// `sign(u) (256 + round(2 (|u| - 4)))`. Monotonic; saturates at the i16 range (16,000 voxels,
/// far beyond any grid of up to 1024 cells per side).
fn code(v: f32, inv_h: f32) -> i16 {
    let u = v * inv_h;
    let a = u.abs();
    let steps = if a <= NEAR_BAND {
        u * NEAR_STEPS
    } else {
        (NEAR_CODES + ((a - NEAR_BAND) * FAR_STEPS).round()).copysign(u)
    };
    // `as` saturates (and maps NaN to 0).
    steps.round() as i16
}

/// The value of a code, in voxels (branch-free, so the decoding loop vectorises).
#[inline]
fn voxels(q: i16) -> f32 {
    let a = q.unsigned_abs() as f32;
    let near = a * (1.0 / NEAR_STEPS);
    let far = NEAR_BAND + (a - NEAR_CODES) * (1.0 / FAR_STEPS);
    let u = if a <= NEAR_CODES { near } else { far };
    u.copysign(q as f32)
}

fn zigzag(d: i16) -> u16 {
    ((d << 1) ^ (d >> 15)) as u16
}

fn unzigzag(z: u16) -> i16 {
    ((z >> 1) as i16) ^ -((z & 1) as i16)
}

/// Encodes a `dim^3` grid (`[i][j][k]`, `k` fastest) of voxel size `voxel` metres.
pub fn encode_grid(values: &[f32], dim: u32, voxel: f64) -> Vec<u8> {
    let n = values.len();
    let row = (dim as usize).max(1);
    let inv_h = (1.0 / voxel) as f32;
    let mut planes = vec![0u8; 2 * n];
    let (lo, hi) = planes.split_at_mut(n);
    for (r, chunk) in values.chunks(row).enumerate() {
        let mut prev = 0i16;
        for (c, &v) in chunk.iter().enumerate() {
            let q = code(v, inv_h);
            let z = zigzag(q.wrapping_sub(prev));
            prev = q;
            let i = r * row + c;
            lo[i] = z as u8;
            hi[i] = (z >> 8) as u8;
        }
    }
    // Compressing an in-memory buffer cannot fail.
    zstd::bulk::compress(&planes, ZSTD_LEVEL).expect("compressing an in-memory buffer")
}

/// Decodes what [`encode_grid`] wrote: `dim^3` values in metres. Fails cleanly on damaged bytes
/// (memory is bounded by the expected size, never by what the bytes claim).
pub fn decode_grid(bytes: &[u8], dim: u32, voxel: f64) -> Result<Vec<f32>, CompactError> {
    if dim == 0 || dim > super::MAX_DIM {
        return Err(CompactError::Dim(dim));
    }
    let row = dim as usize;
    let n = row * row * row;
    let planes = zstd::bulk::decompress(bytes, 2 * n)
        .map_err(|e| CompactError::Decompress(e.to_string()))?;
    if planes.len() != 2 * n {
        return Err(CompactError::Length { found: planes.len(), dim, want: 2 * n });
    }
    let (lo, hi) = planes.split_at(n);
    // Rows are independent (each restarts its prefix sum), so slabs of constant i decode in
    // parallel into their part of the output; the values do not depend on the split. Per row:
    // the prefix sums (a dependency chain of adds) into a small buffer, then the codes' values,
    // which the compiler vectorises.
    use rayon::prelude::*;
    let h = voxel as f32;
    let slab = row * row;
    let mut out = vec![0f32; n];
    out.par_chunks_mut(slab).zip(lo.par_chunks(slab).zip(hi.par_chunks(slab))).for_each(
        |(o, (l, hh))| {
            let mut codes = vec![0i16; row];
            for ((orow, lrow), hrow) in
                o.chunks_exact_mut(row).zip(l.chunks_exact(row)).zip(hh.chunks_exact(row))
            {
                let mut prev = 0i16;
                for ((c, &a), &b) in codes.iter_mut().zip(lrow).zip(hrow) {
                    prev = prev.wrapping_add(unzigzag(a as u16 | (b as u16) << 8));
                    *c = prev;
                }
                for (x, &q) in orow.iter_mut().zip(&codes) {
                    *x = voxels(q) * h;
                }
            }
        },
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::{self, SdfParams, testmesh};

    #[test]
    fn zigzag_round_trips_every_i16() {
        for d in i16::MIN..=i16::MAX {
            assert_eq!(unzigzag(zigzag(d)), d);
        }
    }

    /// A grid of a sphere, turned off the axes so that no two cells repeat by symmetry: the
    /// errors stay inside the contract, near and far, and signs are kept.
    #[test]
    fn round_trip_stays_within_the_error_contract() {
        let mesh = testmesh::icosphere(3, 0.04, [0.003, -0.002, 0.001]);
        let grid = sdf::compute(&mesh, &SdfParams { dim: 40, padding: 5 }).unwrap();
        let h = grid.voxel_size as f32;
        let enc = encode_grid(&grid.values, grid.dim, grid.voxel_size);
        let dec = decode_grid(&enc, grid.dim, grid.voxel_size).unwrap();
        assert_eq!(dec.len(), grid.values.len());
        let (mut near, mut far) = (0.0f32, 0.0f32);
        for (a, b) in grid.values.iter().zip(&dec) {
            let e = (a - b).abs() / h;
            if a.abs() <= NEAR_BAND * h {
                near = near.max(e);
            } else {
                far = far.max(e);
                assert_eq!(a.signum(), b.signum(), "far values keep their sign");
            }
            assert!(*a as f64 * *b as f64 >= 0.0, "{a} became {b}");
        }
        assert!(near <= 1.0 / 128.0 + 1e-4, "near error {near} voxel");
        assert!(far <= 0.25 + 1e-4, "far error {far} voxel");
        assert!(near > 0.0 && far > 0.03, "the test exercises both bands");
        assert!(enc.len() * 8 < 4 * grid.values.len(), "at least 8x smaller than f32");
    }

    #[test]
    fn damaged_bytes_are_errors() {
        let values = vec![0.01f32; 8 * 8 * 8];
        let enc = encode_grid(&values, 8, 0.01);
        assert!(matches!(
            decode_grid(&enc[..enc.len() / 2], 8, 0.01),
            Err(CompactError::Decompress(_))
        ));
        assert!(matches!(decode_grid(&enc, 9, 0.01), Err(CompactError::Length { .. })));
        assert!(matches!(
            decode_grid(&enc, 7, 0.01),
            Err(CompactError::Decompress(_)) | Err(CompactError::Length { .. })
        ));
        assert_eq!(decode_grid(&enc, 0, 0.01), Err(CompactError::Dim(0)));
        let err = decode_grid(b"not zstd", 8, 0.01).unwrap_err().to_string();
        assert!(err.contains("does not decompress"), "{err}");
    }
}

//! The one distance kernel of the index, for the graph build and the search: squared L2 in
//! sixteen independent lanes, written out for AVX-512 and AVX2 (chosen at run time) and as a
//! portable loop, all giving identical bits; and the `hnsw_rs` graph type it parameterises.

use hnsw_rs::hnsw::Hnsw;

/// Squared Euclidean distance. Sixteen independent partial sums let the compiler use SIMD
/// registers without reassociating floats, so every instruction set gives identical bits.
#[inline(always)]
pub(super) fn l2_sq_lanes(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<16>();
    let (cb, rb) = b[..n].as_chunks::<16>();
    let mut acc = [0.0f32; 16];
    for (x, y) in ca.iter().zip(cb) {
        for i in 0..16 {
            let d = x[i] - y[i];
            acc[i] += d * d;
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    let mut w = 8;
    while w > 0 {
        for i in 0..w {
            acc[i] += acc[i + w];
        }
        w /= 2;
    }
    acc[0] + tail
}

/// [`l2_sq_lanes`] with the sixteen lanes in two AVX registers (the compiler's own vectorisation
/// of the portable loop used 2-lane operations). Same operations in the same order per lane, and
/// the same reduction tree, so the bits are identical.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn l2_sq_avx2(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<16>();
    let (cb, rb) = b[..n].as_chunks::<16>();
    let mut lo = _mm256_setzero_ps();
    let mut hi = _mm256_setzero_ps();
    for (x, y) in ca.iter().zip(cb) {
        // SAFETY: each load reads 8 floats at offset 0 or 8 of a 16-float array.
        let (x0, x1, y0, y1) = unsafe {
            (
                _mm256_loadu_ps(x.as_ptr()),
                _mm256_loadu_ps(x.as_ptr().add(8)),
                _mm256_loadu_ps(y.as_ptr()),
                _mm256_loadu_ps(y.as_ptr().add(8)),
            )
        };
        let d0 = _mm256_sub_ps(x0, y0);
        let d1 = _mm256_sub_ps(x1, y1);
        lo = _mm256_add_ps(lo, _mm256_mul_ps(d0, d0));
        hi = _mm256_add_ps(hi, _mm256_mul_ps(d1, d1));
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    // The tree of l2_sq_lanes: lane i += lane i+8, then i+4, i+2, i+1.
    let s8 = _mm256_add_ps(lo, hi);
    let s4 = _mm_add_ps(_mm256_castps256_ps128(s8), _mm256_extractf128_ps::<1>(s8));
    let s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
    let s1 = _mm_add_ss(s2, _mm_shuffle_ps::<0b01>(s2, s2));
    _mm_cvtss_f32(s1) + tail
}

/// [`l2_sq_lanes`] with the sixteen lanes in one AVX-512 register; identical bits again.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) fn l2_sq_avx512(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<16>();
    let (cb, rb) = b[..n].as_chunks::<16>();
    let mut acc = _mm512_setzero_ps();
    for (x, y) in ca.iter().zip(cb) {
        // SAFETY: each load reads the 16 floats of a 16-float array.
        let (x, y) = unsafe { (_mm512_loadu_ps(x.as_ptr()), _mm512_loadu_ps(y.as_ptr())) };
        let d = _mm512_sub_ps(x, y);
        acc = _mm512_add_ps(acc, _mm512_mul_ps(d, d));
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    let upper = _mm512_shuffle_f32x4::<0b11_10_11_10>(acc, acc); // lanes 8..16 moved down
    let s8 = _mm256_add_ps(_mm512_castps512_ps256(acc), _mm512_castps512_ps256(upper));
    let s4 = _mm_add_ps(_mm256_castps256_ps128(s8), _mm256_extractf128_ps::<1>(s8));
    let s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
    let s1 = _mm_add_ss(s2, _mm_shuffle_ps::<0b01>(s2, s2));
    _mm_cvtss_f32(s1) + tail
}

/// Squared Euclidean distance between two equal-length slices (the shorter length if not).
#[inline]
pub(super) fn l2_sq(a: &[f32], b: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { l2_sq_avx512(a, b) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { l2_sq_avx2(a, b) };
        }
    }
    l2_sq_lanes(a, b)
}

/// The distance `hnsw_rs` builds the graph with: Euclidean, through the same kernel as search.
/// Its type name is written into `hnsw_rs` dump files, which check it on reload.
#[derive(Debug, Default, Clone, Copy)]
pub struct EuclideanF32;

impl hnsw_rs::anndists::dist::Distance<f32> for EuclideanF32 {
    fn eval(&self, va: &[f32], vb: &[f32]) -> f32 {
        l2_sq(va, vb).sqrt()
    }
}

pub(super) type Graph = Hnsw<'static, f32, EuclideanF32>;

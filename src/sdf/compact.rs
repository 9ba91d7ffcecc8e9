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
//! Decoding rebuilds the full `dim^3` f32 grid, so queries run on an aligned slice exactly as on
//! a freshly computed grid: about 1.4 ms for 100^3 on 2 busy cores, 1.0 ms of it zstd's one
//! frame, against 2.7 ms before the SIMD row kernel (`cargo bench --bench sdf_read`).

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

/// The value of a code, in voxels: the definition (schema/v2.md), which the scalar kernel uses;
/// the SIMD kernels use [`value`], which computes the same bits.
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
///
/// The zstd context and the planes' buffer are reused between calls ([`Scratch`]), the output
/// is written once without being zeroed first, and the rows run through [`decode_slab`]'s SIMD
/// kernel, on this thread and on any rayon thread that is free ([`Slabs`]). The values are
/// bit-identical to the scalar loop's.
pub fn decode_grid(bytes: &[u8], dim: u32, voxel: f64) -> Result<Vec<f32>, CompactError> {
    if dim == 0 || dim > super::MAX_DIM {
        return Err(CompactError::Dim(dim));
    }
    let row = dim as usize;
    let n = row * row * row;
    let mut scratch = Scratch::take()?;
    let planes = scratch.decompress(bytes, 2 * n, dim)?;
    let mut out = Vec::with_capacity(n);
    Slabs::decode(planes, row, voxel as f32, &mut out.spare_capacity_mut()[..n]);
    // SAFETY: `Slabs::decode` returned, so all `n` slots were written: every slab was claimed
    // exactly once, and `decode_slab` writes every value of every row of its slab.
    unsafe { out.set_len(n) };
    scratch.give_back();
    Ok(out)
}

/// The slabs (rows of constant `i`) of one grid being decoded. Rows are independent (each
/// restarts its prefix sum), so any thread may decode any slab into its part of the output and
/// the values do not depend on the split. The calling thread claims slabs one by one from
/// `next` until none is left; each rayon pool thread is offered a task that claims them too.
/// The caller never waits for a task to start: on a busy machine (or inside a busy pool) the
/// caller decodes everything itself and a task that starts later finds the grid `closed` and
/// touches nothing. It only waits for tasks that are decoding a slab that moment (`busy`), a few
/// microseconds. Handing the whole loop to rayon instead (`par_chunks`, as before) puts the
/// caller to sleep until the pool is done: measured interleaved on a loaded 2-core machine, that
/// was 3 to 5% slower than this in each of three runs (1.34 against 1.28 ms per 100^3 grid in
/// the first), and this never slower than the calling thread alone.
struct Slabs {
    lo: *const u8,
    hi: *const u8,
    out: *mut MaybeUninit<f32>,
    row: usize,
    count: usize,
    h: f32,
    kernel: Kernel,
    next: AtomicUsize,
    busy: AtomicUsize,
    closed: AtomicBool,
}

// SAFETY: the pointers are only dereferenced in `claim_all`, by the calling thread of `decode`
// while it borrows the buffers, and by helper tasks only while `busy` counts them after they saw
// `closed` false, which `decode` waits out before returning. Slabs are claimed exactly once
// (`next`), so no two threads write the same part of `out`; `lo` and `hi` are only read.
unsafe impl Send for Slabs {}
// SAFETY: as for `Send`.
unsafe impl Sync for Slabs {}

impl Slabs {
    /// Decodes `planes` (the low bytes of `out.len()` codes, then the high bytes) into `out`.
    fn decode(planes: &[u8], row: usize, h: f32, out: &mut [MaybeUninit<f32>]) {
        let n = out.len();
        assert!(planes.len() == 2 * n && n.is_multiple_of(row * row), "planes of a {row}^3 grid");
        let count = n / (row * row);
        let slabs = Arc::new(Slabs {
            lo: planes.as_ptr(),
            // SAFETY: `n <= planes.len()`.
            hi: unsafe { planes.as_ptr().add(n) },
            out: out.as_mut_ptr(),
            row,
            count,
            h,
            kernel: Kernel::detect(),
            next: AtomicUsize::new(0),
            busy: AtomicUsize::new(0),
            closed: AtomicBool::new(false),
        });
        // Closes the grid and waits out the busy helpers even if this thread unwinds.
        struct Close<'a>(&'a Slabs);
        impl Drop for Close<'_> {
            fn drop(&mut self) {
                self.0.closed.store(true, SeqCst);
                let mut spins = 0u32;
                while self.0.busy.load(SeqCst) != 0 {
                    spins += 1;
                    if spins < 1000 {
                        std::hint::spin_loop();
                    } else {
                        std::thread::yield_now();
                    }
                }
            }
        }
        let close = Close(&slabs);
        let helpers = rayon::current_num_threads().min(count.saturating_sub(1));
        for _ in 0..helpers {
            let s = Arc::clone(&slabs);
            rayon::spawn(move || {
                s.busy.fetch_add(1, SeqCst);
                if !s.closed.load(SeqCst) {
                    // SAFETY: counted in `busy` with `closed` still false: `decode` has not
                    // returned and will not until this task leaves `busy`.
                    unsafe { s.claim_all() };
                }
                s.busy.fetch_sub(1, SeqCst);
            });
        }
        // SAFETY: this thread borrows the buffers for the whole call.
        unsafe { slabs.claim_all() };
        drop(close);
    }

    /// Claims slabs and decodes them until none is left.
    ///
    /// # Safety
    /// The buffers given to `decode` must be alive: called by its own thread, or by a helper
    /// counted in `busy` that saw `closed` false.
    unsafe fn claim_all(&self) {
        let slab = self.row * self.row;
        loop {
            let i = self.next.fetch_add(1, Relaxed);
            if i >= self.count {
                return;
            }
            // SAFETY: slab `i < count` lies inside both planes and inside `out`, and it is this
            // thread's alone: `next` handed it out once.
            let (lo, hi, out) = unsafe {
                (
                    std::slice::from_raw_parts(self.lo.add(i * slab), slab),
                    std::slice::from_raw_parts(self.hi.add(i * slab), slab),
                    std::slice::from_raw_parts_mut(self.out.add(i * slab), slab),
                )
            };
            self.kernel.slab(lo, hi, self.row, self.h, out);
        }
    }
}

/// A zstd context and a buffer for the two byte planes, kept for the next grid, so that a read
/// allocates nothing but its output. (`bulk::decompress` made a context and a 2 MB buffer each
/// time: 0 to 0.13 ms of a 100^3 read here, depending on whether the allocator handed back
/// recycled or fresh memory.) At most [`Scratch::KEPT`] are kept, each with a buffer of at most
/// [`Scratch::KEEP_BYTES`], so what stays allocated is bounded whatever the number of threads.
struct Scratch {
    dctx: zstd::bulk::Decompressor<'static>,
    /// Zero-initialised once, then only overwritten (zstd writes into an initialised slice).
    planes: Vec<u8>,
}

static SCRATCH: std::sync::Mutex<Vec<Scratch>> = std::sync::Mutex::new(Vec::new());

impl Scratch {
    /// How many are kept between calls (a reader or two; more threads make their own).
    const KEPT: usize = 2;
    /// The largest planes buffer kept: a 128^3 grid's (4 MB).
    const KEEP_BYTES: usize = 2 * 128 * 128 * 128;

    fn take() -> Result<Scratch, CompactError> {
        let kept = SCRATCH.lock().ok().and_then(|mut pool| pool.pop());
        match kept {
            Some(s) => Ok(s),
            None => Ok(Scratch {
                dctx: zstd::bulk::Decompressor::new()
                    .map_err(|e| CompactError::Decompress(e.to_string()))?,
                planes: Vec::new(),
            }),
        }
    }

    /// The frame decompressed into exactly `want` bytes, or the error `decode_grid` always gave:
    /// `Decompress` when the frame is damaged or longer, `Length` when it is shorter.
    fn decompress(&mut self, bytes: &[u8], want: usize, dim: u32) -> Result<&[u8], CompactError> {
        if self.planes.len() < want {
            // A fresh zeroed allocation (calloc: the kernel's zero pages), never a copy.
            self.planes = vec![0u8; want];
        }
        let dst = &mut self.planes[..want];
        let found = self
            .dctx
            .decompress_to_buffer(bytes, dst)
            .map_err(|e| CompactError::Decompress(e.to_string()))?;
        if found != want {
            return Err(CompactError::Length { found, dim, want });
        }
        Ok(&self.planes[..want])
    }

    /// Keeps this one for the next call unless enough are kept or its buffer is large.
    fn give_back(self) {
        if self.planes.len() <= Self::KEEP_BYTES
            && let Ok(mut pool) = SCRATCH.lock()
            && pool.len() < Self::KEPT
        {
            pool.push(self);
        }
    }
}

/// Which row kernel this CPU runs (AVX2 is checked once per grid; the check is cached).
#[derive(Clone, Copy)]
enum Kernel {
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Sse2,
    #[cfg(not(target_arch = "x86_64"))]
    Scalar,
}

impl Kernel {
    fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") { Kernel::Avx2 } else { Kernel::Sse2 }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Kernel::Scalar
    }

    fn slab(self, lo: &[u8], hi: &[u8], row: usize, h: f32, out: &mut [MaybeUninit<f32>]) {
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                // SAFETY: `detect` chose this kernel because the CPU has AVX2.
                unsafe { x86::decode_slab_avx2(lo, hi, row, h, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Sse2 => decode_slab(lo, hi, row, h, out),
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Scalar => decode_slab_scalar(lo, hi, row, h, out),
        }
    }
}

use std::mem::MaybeUninit;
use std::sync::Arc;
use std::sync::atomic::Ordering::{Relaxed, SeqCst};
use std::sync::atomic::{AtomicBool, AtomicUsize};

/// The value of a code times the voxel size, as [`voxels`]` * h` computes it, in a form the
/// compiler vectorises without branches. Far codes: `sign(q) (4 + (|q| - 256) / 2)` is
/// `q / 2 - sign(q) 124`. Every step is exact (small integers, halves, a power-of-two scale), so
/// the one rounding is the product with `h`, as before (`fast_values_equal_voxels`).
#[inline(always)]
fn value(q: i16, h: f32) -> f32 {
    let v = q as f32;
    let near = v * (1.0 / NEAR_STEPS);
    let far = v * (1.0 / FAR_STEPS) - (NEAR_CODES / FAR_STEPS - NEAR_BAND).copysign(v);
    let m = 0u32.wrapping_sub((v.abs() <= NEAR_CODES) as u32);
    f32::from_bits((near.to_bits() & m) | (far.to_bits() & !m)) * h
}

/// One slab of rows (`lo`, `hi` its two planes, `out` its values): per row, the codes (SSE2
/// unzigzag and prefix sums, [`x86::row_codes`]), then their values (vectorised by the compiler,
/// eight lanes wide where [`x86::decode_slab_avx2`] compiles it for AVX2).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn decode_slab(lo: &[u8], hi: &[u8], row: usize, h: f32, out: &mut [MaybeUninit<f32>]) {
    let mut codes = [0i16; super::MAX_DIM as usize];
    let codes = &mut codes[..row];
    for ((orow, lrow), hrow) in
        out.chunks_exact_mut(row).zip(lo.chunks_exact(row)).zip(hi.chunks_exact(row))
    {
        // SAFETY: SSE2 is part of every x86_64 CPU.
        unsafe { x86::row_codes(lrow, hrow, codes) };
        for (x, &q) in orow.iter_mut().zip(codes.iter()) {
            x.write(value(q, h));
        }
    }
}

/// The portable kernel (and the tests' reference): the prefix sum of each row in one scalar loop.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
fn decode_slab_scalar(lo: &[u8], hi: &[u8], row: usize, h: f32, out: &mut [MaybeUninit<f32>]) {
    for ((orow, lrow), hrow) in
        out.chunks_exact_mut(row).zip(lo.chunks_exact(row)).zip(hi.chunks_exact(row))
    {
        let mut prev = 0i16;
        for ((x, &a), &b) in orow.iter_mut().zip(lrow).zip(hrow) {
            prev = prev.wrapping_add(unzigzag(a as u16 | (b as u16) << 8));
            x.write(voxels(prev) * h);
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use std::arch::x86_64::*;

    /// [`decode_slab`] compiled for AVX2 (its values loop then runs eight lanes wide).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn decode_slab_avx2(
        lo: &[u8],
        hi: &[u8],
        row: usize,
        h: f32,
        out: &mut [MaybeUninit<f32>],
    ) {
        decode_slab(lo, hi, row, h, out)
    }

    /// The codes of one row: eight at a time, the bytes interleaved into u16 lanes, unzigzagged,
    /// and prefix-summed in the register in three shift-and-add steps plus the running total of
    /// the lanes before (wrapping i16 adds, as the scalar loop); the last `row % 8` one by one.
    #[target_feature(enable = "sse2")]
    pub(super) fn row_codes(lo: &[u8], hi: &[u8], codes: &mut [i16]) {
        let n = codes.len().min(lo.len()).min(hi.len());
        let zero = _mm_setzero_si128();
        let one = _mm_set1_epi16(1);
        let mut carry = zero;
        let mut k = 0;
        while k + 8 <= n {
            let a = _mm_cvtsi64_si128(i64::from_le_bytes(lo[k..k + 8].try_into().unwrap()));
            let b = _mm_cvtsi64_si128(i64::from_le_bytes(hi[k..k + 8].try_into().unwrap()));
            let z = _mm_unpacklo_epi8(a, b);
            let d = _mm_xor_si128(_mm_srli_epi16(z, 1), _mm_sub_epi16(zero, _mm_and_si128(z, one)));
            let mut x = _mm_add_epi16(d, _mm_slli_si128(d, 2));
            x = _mm_add_epi16(x, _mm_slli_si128(x, 4));
            x = _mm_add_epi16(x, _mm_slli_si128(x, 8));
            x = _mm_add_epi16(x, carry);
            let top = _mm_shufflehi_epi16(x, 0xFF);
            carry = _mm_unpackhi_epi64(top, top);
            // SAFETY: `k + 8 <= n <= codes.len()`: eight i16 in bounds (an unaligned store).
            unsafe { _mm_storeu_si128(codes.as_mut_ptr().add(k).cast(), x) };
            k += 8;
        }
        let mut prev = if k > 0 { codes[k - 1] } else { 0 };
        for ((c, &a), &b) in codes[k..n].iter_mut().zip(&lo[k..n]).zip(&hi[k..n]) {
            prev = prev.wrapping_add(unzigzag(a as u16 | (b as u16) << 8));
            *c = prev;
        }
    }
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

    /// `decode_grid` as it was before the SIMD kernel: one `bulk::decompress`, then the scalar
    /// loop over every row.
    fn reference_decode(bytes: &[u8], dim: u32, voxel: f64) -> Vec<f32> {
        let row = dim as usize;
        let n = row * row * row;
        let planes = zstd::bulk::decompress(bytes, 2 * n).unwrap();
        let mut out = vec![MaybeUninit::new(f32::NAN); n];
        decode_slab_scalar(&planes[..n], &planes[n..], row, voxel as f32, &mut out);
        out.into_iter().map(|x| read_slot(&x)).collect()
    }

    /// The value of an initialised slot (the tests' slots all start initialised).
    fn read_slot(x: &MaybeUninit<f32>) -> f32 {
        // SAFETY: every slot of the tests' buffers is created initialised.
        unsafe { x.assume_init() }
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn fast_values_equal_voxels() {
        for h in [0.001f32, 7.3e-4, 1.0, 0.1 / 89.0] {
            for q in i16::MIN..=i16::MAX {
                assert_eq!(value(q, h).to_bits(), (voxels(q) * h).to_bits(), "q {q}, h {h}");
            }
        }
    }

    /// Every kernel this CPU has against the scalar loop, on random planes (small and extreme
    /// deltas, so the i16 sums wrap) and rows of every length modulo 8.
    #[test]
    fn kernels_agree_with_the_scalar_loop() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        for row in (1..=20).chain([63, 64, 100, 129]) {
            let slab = row * row;
            let lo: Vec<u8> = (0..slab).map(|_| rng.random()).collect();
            let hi: Vec<u8> =
                (0..slab).map(|_| if rng.random_bool(0.7) { 0 } else { rng.random() }).collect();
            let h = 0.37f32;
            let mut want = vec![MaybeUninit::new(f32::NAN); slab];
            decode_slab_scalar(&lo, &hi, row, h, &mut want);
            let want: Vec<f32> = want.iter().map(read_slot).collect();
            let mut kernels = vec![Kernel::detect()];
            #[cfg(target_arch = "x86_64")]
            kernels.push(Kernel::Sse2);
            for k in kernels {
                let mut got = vec![MaybeUninit::new(f32::NAN); slab];
                k.slab(&lo, &hi, row, h, &mut got);
                let got: Vec<f32> = got.iter().map(read_slot).collect();
                assert_eq!(bits(&got), bits(&want), "row {row}");
            }
        }
    }

    /// The paper's 100^3 grids of two shared fixture meshes, and an odd size (rows of 37 leave
    /// a tail of 5 after the SIMD steps): `decode_grid` gives exactly the old decoding's bits,
    /// also when the kept buffer is larger than the grid.
    #[test]
    fn decode_matches_the_old_decoding_on_real_grids() {
        let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/meshes"));
        for (name, dim) in
            [("mug_r04_h10.obj", 100), ("bottle_r03_h15.stl", 100), ("mug_r04_h10.obj", 37)]
        {
            let path = dir.join(name);
            let bytes = std::fs::read(&path).unwrap();
            let format = crate::mesh::import::Format::from_path(&path).unwrap();
            let mesh = crate::mesh::import::parse(&bytes, format).unwrap();
            let grid = sdf::compute(&mesh, &SdfParams { dim, padding: 5 }).unwrap();
            let enc = encode_grid(&grid.values, grid.dim, grid.voxel_size);
            let want = reference_decode(&enc, grid.dim, grid.voxel_size);
            for _ in 0..2 {
                let got = decode_grid(&enc, grid.dim, grid.voxel_size).unwrap();
                assert_eq!(bits(&got), bits(&want), "{name} at {dim}^3");
            }
        }
    }

    /// A pool whose other thread is busy: the decoding thread does every slab itself and
    /// returns without waiting for its helper tasks to start (they sit in its own queue, so
    /// waiting would hang this test); they run after it and touch nothing, and later decodes on
    /// the same pool are exact.
    #[test]
    fn a_busy_pool_neither_delays_nor_disturbs_a_decode() {
        use std::sync::mpsc::channel;
        let values: Vec<f32> = (0..24 * 24 * 24).map(|i| ((i % 97) as f32 - 40.0) * 1e-3).collect();
        let enc = encode_grid(&values, 24, 0.002);
        let want = reference_decode(&enc, 24, 0.002);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let (started, is_started) = channel::<()>();
        let (release, is_released) = channel::<()>();
        pool.spawn(move || {
            started.send(()).unwrap();
            is_released.recv().unwrap();
        });
        is_started.recv().unwrap();
        let got = pool.install(|| decode_grid(&enc, 24, 0.002).unwrap());
        assert_eq!(bits(&got), bits(&want));
        drop(got);
        release.send(()).unwrap();
        for _ in 0..3 {
            let again = pool.install(|| decode_grid(&enc, 24, 0.002).unwrap());
            assert_eq!(bits(&again), bits(&want));
        }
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
        // After a larger grid was decoded (its buffer kept), a frame too long for this grid is
        // still refused, and the next good one decodes.
        let big = encode_grid(&vec![0.02f32; 16 * 16 * 16], 16, 0.01);
        assert_eq!(decode_grid(&big, 16, 0.01).unwrap().len(), 16 * 16 * 16);
        assert!(matches!(decode_grid(&enc, 7, 0.01), Err(CompactError::Decompress(_))));
        assert!(matches!(decode_grid(&big, 8, 0.01), Err(CompactError::Decompress(_))));
        assert_eq!(decode_grid(&enc, 8, 0.01).unwrap(), values);
    }
}

//! A small `f32` lane vector in plain Rust. Each operation is a fixed-length loop, which LLVM
//! lowers to single vector instructions (SSE on baseline x86-64; AVX2 inside functions compiled
//! with that feature; NEON on aarch64). Writing the kernels in these terms keeps them
//! vectorised where auto-vectorisation of the scalar code gives up. Masks are lanes of all-ones
//! or all-zeros bits, as the hardware uses them. No operation fuses or reorders arithmetic, so
//! every lane width gives bit-identical results.

use std::ops::{Add, Mul, Sub};

#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct Fv<const N: usize>(pub [f32; N]);

#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct Mv<const N: usize>(pub [u32; N]);

impl<const N: usize> Fv<N> {
    #[inline(always)]
    pub fn splat(x: f32) -> Self {
        Fv([x; N])
    }
    /// `[0, 1, 2, ...]`.
    #[inline(always)]
    pub fn lanes() -> Self {
        let mut r = [0.0; N];
        for (l, v) in r.iter_mut().enumerate() {
            *v = l as f32;
        }
        Fv(r)
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f32, f32) -> f32) -> Self {
        let mut r = [0.0; N];
        for l in 0..N {
            r[l] = f(self.0[l], o.0[l]);
        }
        Fv(r)
    }
    /// Lane-wise `a < b ? a : b` (no NaN handling).
    #[inline(always)]
    pub fn min(self, o: Self) -> Self {
        self.zip(o, |a, b| if a < b { a } else { b })
    }
    /// Lane-wise `a > b ? a : b` (no NaN handling).
    #[inline(always)]
    pub fn max(self, o: Self) -> Self {
        self.zip(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    pub fn lt(self, o: Self) -> Mv<N> {
        let mut r = [0u32; N];
        for l in 0..N {
            r[l] = if self.0[l] < o.0[l] { u32::MAX } else { 0 };
        }
        Mv(r)
    }
    #[inline(always)]
    pub fn gt(self, o: Self) -> Mv<N> {
        o.lt(self)
    }
    /// `m ? a : b` lane-wise.
    #[inline(always)]
    pub fn select(m: Mv<N>, a: Self, b: Self) -> Self {
        let mut r = [0.0; N];
        for l in 0..N {
            r[l] = f32::from_bits((a.0[l].to_bits() & m.0[l]) | (b.0[l].to_bits() & !m.0[l]));
        }
        Fv(r)
    }
}

impl<const N: usize> Mv<N> {
    #[inline(always)]
    pub fn and(self, o: Self) -> Self {
        let mut r = [0u32; N];
        for l in 0..N {
            r[l] = self.0[l] & o.0[l];
        }
        Mv(r)
    }
    /// `m ? a : b` lane-wise on integers.
    #[inline(always)]
    pub fn select_u32(self, a: [u32; N], b: [u32; N]) -> [u32; N] {
        let mut r = [0u32; N];
        for l in 0..N {
            r[l] = (a[l] & self.0[l]) | (b[l] & !self.0[l]);
        }
        r
    }
}

impl<const N: usize> Add for Fv<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.zip(o, |a, b| a + b)
    }
}
impl<const N: usize> Sub for Fv<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.zip(o, |a, b| a - b)
    }
}
impl<const N: usize> Mul for Fv<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.zip(o, |a, b| a * b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes() {
        let a = Fv([1.0, -2.0, 3.0, 0.5]);
        let b = Fv::<4>::splat(1.0);
        assert_eq!((a + b).0, [2.0, -1.0, 4.0, 1.5]);
        assert_eq!((a - b).0, [0.0, -3.0, 2.0, -0.5]);
        assert_eq!((a * a).0, [1.0, 4.0, 9.0, 0.25]);
        assert_eq!(a.min(b).0, [1.0, -2.0, 1.0, 0.5]);
        assert_eq!(a.max(b).0, [1.0, 1.0, 3.0, 1.0]);
        let m = a.lt(b);
        assert_eq!(m.0, [0, u32::MAX, 0, u32::MAX]);
        assert_eq!(Fv::select(m, a, b).0, [1.0, -2.0, 1.0, 0.5]);
        assert_eq!(m.and(a.gt(Fv::splat(0.0))).0, [0, 0, 0, u32::MAX]);
        assert_eq!(m.select_u32([1; 4], [2; 4]), [2, 1, 2, 1]);
        assert_eq!(Fv::<8>::lanes().0, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    }
}

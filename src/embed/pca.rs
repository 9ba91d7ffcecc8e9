//! Principal component analysis of pooled CNN features (DESIGN 2.6): fitting it on a set of
//! objects, projecting one object's features to the embedding, and its plain byte form.
//!
//! A [`Pca`] is plain data (a mean and a row-major matrix of components) so the store can keep
//! it beside the embeddings it made, and [`Pca::id`] names it in their records.
//!
//! # Fitting
//!
//! [`Pca::fit`] centres the `n` samples, forms the `d x d` covariance in `f64` (divided by
//! `n - 1`, or by 1 for a single sample), and takes its symmetric eigendecomposition with
//! nalgebra. Components are ordered by decreasing variance (ties by eigenvector index), and each
//! sign is fixed so that its entry of largest magnitude (the first such on ties) is positive.
//! The output always has the requested number of coordinates: when the data has fewer
//! directions of variance than that (fewer than `dims + 1` samples give rank at most `n - 1`, and
//! `d` may itself be smaller), the missing components are zero rows, so those coordinates are
//! always 0 and Euclidean distances are those of the components that exist. A component whose
//! variance is at most [`RANK_TOL`] times the largest counts as missing, which keeps the
//! arbitrary basis of a numerical null space out of the result.
//!
//! # Byte layout (version [`PCA_FORMAT_VERSION`]), all little-endian
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"DXPC"` |
//! | 4 | 4 | u32 format version |
//! | 8 | 4 | u32 `dim_in` (d) |
//! | 12 | 4 | u32 `dim_out` (k) |
//! | 16 | 4 | u32 number of samples fitted |
//! | 20 | 4d | f32 mean |
//! | 20 + 4d | 4k | f32 variance of each component |
//! | 20 + 4d + 4k | 4kd | f32 components, row-major (component-major) |

use nalgebra::{DMatrix, SymmetricEigen};

/// Version of the byte layout above. Version 1 is the first.
pub const PCA_FORMAT_VERSION: u32 = 1;

const MAGIC: &[u8; 4] = b"DXPC";

/// Components with variance at most this fraction of the largest are treated as absent.
pub const RANK_TOL: f64 = 1e-9;

/// Why a PCA cannot be fitted, applied or decoded.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum PcaError {
    #[error("no samples to fit the pca on; embed at least one object first")]
    NoSamples,
    #[error("{len} values do not form rows of {dim}")]
    Ragged { len: usize, dim: usize },
    #[error(
        "feature vector has {found} values but the pca was fitted on {expected}; refit it for this model"
    )]
    DimensionMismatch { expected: usize, found: usize },
    #[error("a feature value is not finite")]
    NonFinite,
    #[error("pca bytes are corrupt: {0}")]
    Corrupt(&'static str),
    #[error(
        "pca format version {found} is not supported (this build reads version {supported}); refit the pca"
    )]
    Version { found: u32, supported: u32 },
}

/// A fitted projection from `dim_in` features to `dim_out` coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Pca {
    pub dim_in: usize,
    pub dim_out: usize,
    /// How many samples it was fitted on.
    pub samples: usize,
    /// `dim_in` values.
    pub mean: Vec<f32>,
    /// `dim_out` values, decreasing; 0 for a missing component.
    pub variances: Vec<f32>,
    /// `dim_out * dim_in` values, one unit component per row, zero rows for missing ones.
    pub components: Vec<f32>,
}

impl Pca {
    /// Fits on `rows`, `samples x dim_in` values in row-major order, keeping `dim_out`
    /// coordinates (see the module docs for fewer samples than that).
    pub fn fit(rows: &[f32], dim_in: usize, dim_out: usize) -> Result<Pca, PcaError> {
        if dim_in == 0 || rows.is_empty() {
            return Err(PcaError::NoSamples);
        }
        if !rows.len().is_multiple_of(dim_in) {
            return Err(PcaError::Ragged { len: rows.len(), dim: dim_in });
        }
        if rows.iter().any(|x| !x.is_finite()) {
            return Err(PcaError::NonFinite);
        }
        let n = rows.len() / dim_in;
        let x = DMatrix::from_fn(n, dim_in, |i, j| rows[i * dim_in + j] as f64);
        let mean = x.row_mean();
        let mut centred = x;
        for mut row in centred.row_iter_mut() {
            row -= &mean;
        }
        let denom = if n > 1 { (n - 1) as f64 } else { 1.0 };
        let cov = (centred.transpose() * &centred) / denom;
        let eig = SymmetricEigen::new(cov);
        let mut order: Vec<usize> = (0..dim_in).collect();
        // Stable sort: equal eigenvalues keep nalgebra's (deterministic) order.
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let top = eig.eigenvalues[order[0]].max(0.0);

        let mut variances = vec![0.0f32; dim_out];
        let mut components = vec![0.0f32; dim_out * dim_in];
        for (k, &e) in order.iter().take(dim_out).enumerate() {
            let var = eig.eigenvalues[e];
            if var.is_nan() || var <= RANK_TOL * top {
                break;
            }
            let v = eig.eigenvectors.column(e);
            let mut lead = 0;
            for i in 1..dim_in {
                if v[i].abs() > v[lead].abs() {
                    lead = i;
                }
            }
            let sign = if v[lead] < 0.0 { -1.0 } else { 1.0 };
            for i in 0..dim_in {
                components[k * dim_in + i] = (sign * v[i]) as f32;
            }
            variances[k] = var as f32;
        }
        Ok(Pca {
            dim_in,
            dim_out,
            samples: n,
            mean: mean.iter().map(|&m| m as f32).collect(),
            variances,
            components,
        })
    }

    /// Number of components that exist (non-zero rows).
    pub fn rank(&self) -> usize {
        self.variances.iter().take_while(|&&v| v > 0.0).count()
    }

    /// The `dim_out` coordinates of `features` (`dim_in` values).
    pub fn project(&self, features: &[f32]) -> Result<Vec<f32>, PcaError> {
        if features.len() != self.dim_in {
            return Err(PcaError::DimensionMismatch {
                expected: self.dim_in,
                found: features.len(),
            });
        }
        let centred: Vec<f64> =
            features.iter().zip(&self.mean).map(|(&x, &m)| x as f64 - m as f64).collect();
        Ok(self
            .components
            .chunks_exact(self.dim_in)
            .map(|c| c.iter().zip(&centred).map(|(&a, &b)| a as f64 * b).sum::<f64>() as f32)
            .collect())
    }

    /// The byte form documented in the module docs.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out =
            Vec::with_capacity(20 + 4 * (self.dim_in + self.dim_out + self.components.len()));
        out.extend_from_slice(MAGIC);
        for v in [PCA_FORMAT_VERSION, self.dim_in as u32, self.dim_out as u32, self.samples as u32]
        {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for x in self.mean.iter().chain(&self.variances).chain(&self.components) {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out
    }

    /// Decodes [`Pca::to_bytes`], checking every length; untrusted input gives an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Pca, PcaError> {
        if bytes.len() < 20 || &bytes[..4] != MAGIC {
            return Err(PcaError::Corrupt("missing header"));
        }
        let word = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().expect("four bytes"));
        let version = word(4);
        if version != PCA_FORMAT_VERSION {
            return Err(PcaError::Version { found: version, supported: PCA_FORMAT_VERSION });
        }
        let (dim_in, dim_out, samples) = (word(8) as usize, word(12) as usize, word(16) as usize);
        let floats = dim_out
            .checked_mul(dim_in)
            .and_then(|c| c.checked_add(dim_in + dim_out))
            .ok_or(PcaError::Corrupt("dimensions overflow"))?;
        if dim_in == 0
            || bytes.len() - 20
                != floats.checked_mul(4).ok_or(PcaError::Corrupt("dimensions overflow"))?
        {
            return Err(PcaError::Corrupt("length does not match the dimensions"));
        }
        let vals: Vec<f32> = bytes[20..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("four bytes")))
            .collect();
        if vals.iter().any(|x| !x.is_finite()) {
            return Err(PcaError::Corrupt("non-finite value"));
        }
        Ok(Pca {
            dim_in,
            dim_out,
            samples,
            mean: vals[..dim_in].to_vec(),
            variances: vals[dim_in..dim_in + dim_out].to_vec(),
            components: vals[dim_in + dim_out..].to_vec(),
        })
    }

    /// A stable name for this PCA: the first 16 hex digits of the BLAKE3 hash of its bytes.
    pub fn id(&self) -> String {
        short_hash(&self.to_bytes())
    }
}

/// The first 16 hex digits of the BLAKE3 hash of `bytes`.
pub(crate) fn short_hash(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex()[..16].to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Samples `x = mean + 3 a u + 1 b v + 0.1 c w` for a fixed orthonormal (u, v, w) in R^5
    /// embedded in R^6 (the last coordinate is constant) and pseudo-random a, b, c.
    fn synthetic() -> (Vec<f32>, [[f64; 6]; 3]) {
        let s = 1.0 / 2f64.sqrt();
        let axes = [
            [s, s, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.6, 0.8, 0.0, 0.0],
            [s, -s, 0.0, 0.0, 0.0, 0.0],
        ];
        let scales = [3.0, 1.0, 0.1];
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut unit = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut rows = Vec::new();
        for _ in 0..400 {
            let coef = [unit(), unit(), unit()];
            for i in 0..6 {
                let mut x = [1.0, -2.0, 0.5, 0.0, 4.0, 7.0][i];
                for k in 0..3 {
                    x += scales[k] * coef[k] * axes[k][i];
                }
                rows.push(x as f32);
            }
        }
        (rows, axes)
    }

    #[test]
    fn recovers_known_axes_in_order() {
        let (rows, axes) = synthetic();
        let pca = Pca::fit(&rows, 6, 4).unwrap();
        assert_eq!(pca.rank(), 3);
        for (k, axis) in axes.iter().enumerate() {
            let c = &pca.components[k * 6..(k + 1) * 6];
            let dot: f64 = c.iter().zip(axis).map(|(&a, &b)| a as f64 * b).sum();
            assert_relative_eq!(dot.abs(), 1.0, epsilon = 1e-4);
        }
        // Variance of a uniform(-1, 1) coefficient is 1/3.
        assert_relative_eq!(pca.variances[0] as f64, 9.0 / 3.0, max_relative = 0.15);
        assert_relative_eq!(pca.variances[1] as f64, 1.0 / 3.0, max_relative = 0.15);
        // The fourth direction has no variance: a zero row and a zero coordinate.
        assert!(pca.components[18..24].iter().all(|&x| x == 0.0));
        let y = pca.project(&rows[..6]).unwrap();
        assert_eq!(y.len(), 4);
        assert_eq!(y[3], 0.0);
        // The mean projects to the origin.
        let m = pca.project(&pca.mean).unwrap();
        assert!(m.iter().all(|x| x.abs() < 1e-5));
    }

    #[test]
    fn fit_is_deterministic_and_sign_fixed() {
        let (rows, _) = synthetic();
        let a = Pca::fit(&rows, 6, 3).unwrap();
        let b = Pca::fit(&rows, 6, 3).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.id(), b.id());
        for c in a.components.chunks_exact(6) {
            let lead = c.iter().copied().fold(0.0f32, |m, x| if x.abs() > m.abs() { x } else { m });
            assert!(lead > 0.0);
        }
        // Negating the data flips no sign: the components are the same.
        let neg: Vec<f32> = rows.iter().map(|x| -x).collect();
        let c = Pca::fit(&neg, 6, 3).unwrap();
        for (x, y) in a.components.iter().zip(&c.components) {
            assert!((x - y).abs() < 1e-4);
        }
    }

    #[test]
    fn fewer_samples_than_dimensions_pad_with_zeros() {
        let rows = [1.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, 0.0];
        let pca = Pca::fit(&rows, 4, 100).unwrap();
        assert_eq!(pca.dim_out, 100);
        assert_eq!(pca.rank(), 2);
        let y = pca.project(&rows[..4]).unwrap();
        assert_eq!(y.len(), 100);
        assert!(y[2..].iter().all(|&x| x == 0.0));
        // A single sample gives an all-zero projection rather than an error.
        let one = Pca::fit(&rows[..4], 4, 100).unwrap();
        assert_eq!(one.rank(), 0);
        assert!(one.project(&rows[4..8]).unwrap().iter().all(|&x| x == 0.0));
    }

    #[test]
    fn bytes_round_trip_and_reject_garbage() {
        let (rows, _) = synthetic();
        let pca = Pca::fit(&rows, 6, 5).unwrap();
        let bytes = pca.to_bytes();
        assert_eq!(bytes.len(), 20 + 4 * (6 + 5 + 30));
        assert_eq!(Pca::from_bytes(&bytes).unwrap(), pca);
        assert_eq!(
            Pca::from_bytes(&bytes[..bytes.len() - 1]),
            Err(PcaError::Corrupt("length does not match the dimensions"))
        );
        assert_eq!(Pca::from_bytes(b"nope"), Err(PcaError::Corrupt("missing header")));
        let mut v2 = bytes.clone();
        v2[4] = 2;
        assert_eq!(Pca::from_bytes(&v2), Err(PcaError::Version { found: 2, supported: 1 }));
        let mut huge = bytes.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(Pca::from_bytes(&huge).is_err());
        assert_eq!(
            pca.project(&[0.0; 5]),
            Err(PcaError::DimensionMismatch { expected: 6, found: 5 })
        );
        assert_eq!(Pca::fit(&[], 6, 5), Err(PcaError::NoSamples));
        assert_eq!(Pca::fit(&[1.0; 7], 6, 5), Err(PcaError::Ragged { len: 7, dim: 6 }));
    }
}

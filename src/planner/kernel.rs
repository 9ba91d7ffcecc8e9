//! The planner's kernel (DESIGN 2.7; paper section VI-B): a squared exponential over three
//! feature maps, the `K x K` candidate kernel and `K x P` prior kernel of one plan, and the prior
//! Beta counts they give.
//!
//! # Feature maps
//!
//! - `phi_g` ([`GraspFeatures::params`], 8 values, the object's canonical frame): the jaw centre
//!   `x` (metres), the unit closing axis `v`, and the moment-arm norms `|c_1 - o|`, `|c_2 - o|`
//!   (metres; `c_i` the contacts, jaw 1 first, `o` the centre of mass).
//! - `phi_d` ([`GraspFeatures::gradients`]): the depthmap gradients of `features::feature_vector`,
//!   `[c_1 grad_x | c_1 grad_y | c_2 grad_x | c_2 grad_y]` (`4 m^2 = 676` dimensionless values for
//!   13 x 13 images); any even length, the same for every grasp of a plan.
//! - `phi_s` ([`ObjectFeatures::embedding`]): the object's shape embedding `psi(O)` (100-d), the
//!   same length for every object of a plan.
//!
//! # Kernel
//!
//! With bandwidths as lengths ([`Bandwidths`], the paper's `C_g, C_d, C_s`):
//!
//! ```text
//! k(i, j) = exp(-( min over contact orders [ |dg|^2 / (2 C_g^2) + |dd|^2 / (2 C_d^2) ]
//!                  + |ds|^2 / (2 C_s^2) ))
//! ```
//!
//! A grasp and the same grasp with its axis reversed are the same physical grasp: the reversed
//! order negates `v`, swaps the two moment-arm norms and swaps the two contacts' halves of
//! `phi_d` ([`GraspFeatures::reversed`]); the kernel takes the smaller exponent over both orders
//! of the second grasp (the same order for `phi_g` and `phi_d`). So `k` is symmetric, lies in
//! `[0, 1]`, is exactly 1 for a grasp against itself or its reversal, and is exactly invariant to
//! reversing either grasp (every squared distance is computed with the reversed pair's terms
//! commuting, so the results are equal bit for bit). An infinite bandwidth drops its map.
//!
//! # Cost
//!
//! Squared distances are accumulated directly as `sum (a_i - b_i)^2` in sixteen `f32` lanes
//! (no `|a|^2 + |b|^2 - 2 a.b` cancellation; sixteen independent sums keep the vector units
//! busy), one pass per contact pairing of `phi_d` (four: both orders); the kernel is rounded
//! once to `f32`. The prior kernel costs `K P (4 * 338 * 3)` flops, about 2.5 G for `K = 250`,
//! `P = 2500` (0.2 to 0.3 s on one core of the development machine, SSE2 only); the candidate
//! kernel is computed on one triangle and mirrored (about 10 ms). Single-threaded: callers
//! parallelise over objects.

// Negated comparisons (`!(a > b)`) are deliberate: they are true for NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::PlanError;

/// Length of `phi_g`: centre (3), axis (3), the two moment-arm norms.
pub const GRASP_PARAMS: usize = 8;

/// One grasp's features: `phi_g` and `phi_d` (module comment).
#[derive(Clone, Debug, PartialEq)]
pub struct GraspFeatures {
    /// `[x, y, z, v_x, v_y, v_z, |c_1 - o|, |c_2 - o|]`, the object's canonical frame, metres.
    pub params: [f32; GRASP_PARAMS],
    /// `features::feature_vector` of the grasp's two contacts (jaw 1 first).
    pub gradients: Vec<f32>,
}

impl GraspFeatures {
    /// From the grasp's geometry in the object's canonical frame: jaw centre, closing axis
    /// (normalised here), the two contacts (jaw 1 first) and the centre of mass.
    pub fn from_geometry(
        center: [f64; 3],
        axis: [f64; 3],
        contacts: [[f64; 3]; 2],
        center_of_mass: [f64; 3],
        gradients: Vec<f32>,
    ) -> Self {
        let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let n = norm(axis);
        let arm = |c: [f64; 3]| {
            norm([c[0] - center_of_mass[0], c[1] - center_of_mass[1], c[2] - center_of_mass[2]])
        };
        let params = [
            center[0] as f32,
            center[1] as f32,
            center[2] as f32,
            (axis[0] / n) as f32,
            (axis[1] / n) as f32,
            (axis[2] / n) as f32,
            arm(contacts[0]) as f32,
            arm(contacts[1]) as f32,
        ];
        GraspFeatures { params, gradients }
    }

    /// The same physical grasp described from the other jaw: axis negated, moment arms and the
    /// two contacts' gradient halves swapped.
    pub fn reversed(&self) -> Self {
        let p = &self.params;
        let params = [p[0], p[1], p[2], -p[3], -p[4], -p[5], p[7], p[6]];
        let h = self.gradients.len() / 2;
        let mut gradients = Vec::with_capacity(self.gradients.len());
        gradients.extend_from_slice(&self.gradients[h..]);
        gradients.extend_from_slice(&self.gradients[..h]);
        GraspFeatures { params, gradients }
    }
}

/// One object's features: its embedding `phi_s` and its grasps.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ObjectFeatures {
    pub embedding: Vec<f32>,
    pub grasps: Vec<GraspFeatures>,
}

/// A stored neighbour: its features and each grasp's `P_F = Z / N`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PriorObject {
    pub features: ObjectFeatures,
    /// One probability in `[0, 1]` per grasp of `features`.
    pub pf: Vec<f64>,
}

impl PriorObject {
    /// `P_F = Z / N` from stored `(Z, N)` counts, one per grasp.
    pub fn from_counts(features: ObjectFeatures, counts: &[(u32, u32)]) -> Result<Self, PlanError> {
        let pf = counts
            .iter()
            .enumerate()
            .map(|(index, &(z, n))| {
                if n == 0 || z > n {
                    Err(PlanError::BadCounts { index, z, n })
                } else {
                    Ok(z as f64 / n as f64)
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(PriorObject { features, pf })
    }
}

/// The bandwidths `C_g, C_d, C_s` as lengths in the units of each map (module comment).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bandwidths {
    /// `C_g`, over `phi_g` (metres and unit-axis components mixed, as the paper does).
    pub grasp: f64,
    /// `C_d`, over `phi_d` (dimensionless slopes).
    pub gradient: f64,
    /// `C_s`, over `phi_s` (embedding units).
    pub shape: f64,
}

impl Default for Bandwidths {
    /// Orders of magnitude only, until [`super::fit::fit_bandwidths`] has been run on a
    /// validation split: `C_g = 0.1` (10 cm of centre or moment arm, or about 6 degrees of axis),
    /// `C_d = 10` (a typical distance between two 676-value gradient vectors of unrelated
    /// surfaces is 10 to 20), `C_s = 1`.
    fn default() -> Self {
        Bandwidths { grasp: 0.1, gradient: 10.0, shape: 1.0 }
    }
}

impl Bandwidths {
    /// Fails unless every bandwidth is positive (infinity allowed: that map is ignored).
    pub fn validate(&self) -> Result<(), PlanError> {
        for (name, value) in [("C_g", self.grasp), ("C_d", self.gradient), ("C_s", self.shape)] {
            if !(value > 0.0) {
                return Err(PlanError::BadBandwidth { name, value });
            }
        }
        Ok(())
    }

    /// `1 / (2 C^2)` for each map, `[grasp, gradient, shape]` (0 for an infinite bandwidth).
    pub fn weights(&self) -> [f64; 3] {
        [self.grasp, self.gradient, self.shape].map(|c| 0.5 / (c * c))
    }
}

/// `w d` with `0 * inf = 0`: an ignored map contributes nothing even at infinite distance.
#[inline]
fn weighted(w: f64, d: f32) -> f64 {
    if w == 0.0 { 0.0 } else { w * d as f64 }
}

/// The squared distances between two grasps, with the second grasp as given (`[0]`) and
/// reversed (`[1]`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GraspDistance {
    /// `|phi_g(a) - phi_g(b)|^2`.
    pub params: [f32; 2],
    /// `|phi_d(a) - phi_d(b)|^2`.
    pub gradients: [f32; 2],
}

impl GraspDistance {
    /// Both orders. Gradient vectors of different lengths are compared on their common halves'
    /// prefix (validated plans never have them).
    pub fn between(a: &GraspFeatures, b: &GraspFeatures) -> Self {
        let (same, rev) = gradient_sq(&a.gradients, &b.gradients);
        GraspDistance {
            params: [params_sq(&a.params, &b.params, false), params_sq(&a.params, &b.params, true)],
            gradients: [same, rev],
        }
    }

    /// `min over orders (w_g |dg|^2 + w_d |dd|^2)` for weights `1 / (2 C^2)`.
    #[inline]
    pub fn exponent(&self, w_grasp: f64, w_gradient: f64) -> f64 {
        let same = weighted(w_grasp, self.params[0]) + weighted(w_gradient, self.gradients[0]);
        let rev = weighted(w_grasp, self.params[1]) + weighted(w_gradient, self.gradients[1]);
        same.min(rev)
    }
}

#[inline]
fn sq(x: f32) -> f32 {
    x * x
}

/// `|phi_g(a) - phi_g(b)|^2`, `b` reversed if `rev`. Summed in groups (centre, axis, arms) whose
/// reversed terms commute, so the value is the same for `(rev a, b)` and `(a, rev b)`.
#[inline]
fn params_sq(a: &[f32; GRASP_PARAMS], b: &[f32; GRASP_PARAMS], rev: bool) -> f32 {
    let c = sq(a[0] - b[0]) + sq(a[1] - b[1]) + sq(a[2] - b[2]);
    let (v, m) = if rev {
        (sq(a[3] + b[3]) + sq(a[4] + b[4]) + sq(a[5] + b[5]), sq(a[6] - b[7]) + sq(a[7] - b[6]))
    } else {
        (sq(a[3] - b[3]) + sq(a[4] - b[4]) + sq(a[5] - b[5]), sq(a[6] - b[6]) + sq(a[7] - b[7]))
    };
    c + v + m
}

const LANES: usize = 16;

#[inline]
fn lanes_sum(acc: &[f32; LANES]) -> f32 {
    // Pairwise, in a fixed order.
    let mut v = *acc;
    let mut n = LANES;
    while n > 1 {
        n /= 2;
        for i in 0..n {
            v[i] += v[i + n];
        }
    }
    v[0]
}

/// `|x - y|^2` over the common prefix, in [`LANES`] `f32` lanes (a loop LLVM vectorises
/// cleanly), summed pairwise in a fixed order.
#[inline]
fn sq_dist(x: &[f32], y: &[f32]) -> f32 {
    let n = x.len().min(y.len());
    let mut acc = [0.0f32; LANES];
    let (mut xa, mut ya) = (x[..n].chunks_exact(LANES), y[..n].chunks_exact(LANES));
    for (p, q) in (&mut xa).zip(&mut ya) {
        for i in 0..LANES {
            acc[i] += sq(p[i] - q[i]);
        }
    }
    let mut tail = 0.0f32;
    for (p, q) in xa.remainder().iter().zip(ya.remainder()) {
        tail += sq(p - q);
    }
    lanes_sum(&acc) + tail
}

/// `(|a_0 - b_0|^2 + |a_1 - b_1|^2, |a_0 - b_1|^2 + |a_1 - b_0|^2)` for halves `a = [a_0 | a_1]`,
/// `b = [b_0 | b_1]`.
#[inline]
fn gradient_sq(a: &[f32], b: &[f32]) -> (f32, f32) {
    let (a0, a1) = a.split_at(a.len() / 2);
    let (b0, b1) = b.split_at(b.len() / 2);
    (sq_dist(a0, b0) + sq_dist(a1, b1), sq_dist(a0, b1) + sq_dist(a1, b0))
}

/// `|a - b|^2` over the common prefix, in `f64` (embeddings).
pub fn shape_distance_sq(a: &[f32], b: &[f32]) -> f64 {
    sq_dist(a, b) as f64
}

/// `k` between grasp `a` of an object with embedding `emb_a` and grasp `b` of one with `emb_b`
/// (module comment). Lengths should match; mismatched vectors are compared on a common prefix.
pub fn kernel(
    a: &GraspFeatures,
    emb_a: &[f32],
    b: &GraspFeatures,
    emb_b: &[f32],
    bw: &Bandwidths,
) -> f64 {
    let [wg, wd, ws] = bw.weights();
    let e = GraspDistance::between(a, b).exponent(wg, wd) + shape_term(ws, emb_a, emb_b);
    (-e).exp()
}

fn shape_term(ws: f64, a: &[f32], b: &[f32]) -> f64 {
    if ws == 0.0 { 0.0 } else { ws * shape_distance_sq(a, b) }
}

/// A dense row-major `f32` matrix of kernel values.
#[derive(Clone, Debug, PartialEq)]
pub struct KernelMatrix {
    rows: usize,
    cols: usize,
    values: Vec<f32>,
}

impl KernelMatrix {
    /// Fails unless `values.len() == rows * cols`.
    pub fn new(rows: usize, cols: usize, values: Vec<f32>) -> Result<Self, PlanError> {
        if rows.checked_mul(cols) != Some(values.len()) {
            return Err(PlanError::LengthMismatch {
                what: "kernel matrix",
                index: 0,
                expected: rows.saturating_mul(cols),
                found: values.len(),
            });
        }
        Ok(KernelMatrix { rows, cols, values })
    }

    /// The `n x n` identity (independent arms).
    pub fn identity(n: usize) -> Self {
        let mut values = vec![0.0; n * n];
        for i in 0..n {
            values[i * n + i] = 1.0;
        }
        KernelMatrix { rows: n, cols: n, values }
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    pub fn get(&self, row: usize, col: usize) -> Option<f32> {
        if row < self.rows && col < self.cols {
            Some(self.values[row * self.cols + col])
        } else {
            None
        }
    }

    pub fn row(&self, row: usize) -> Option<&[f32]> {
        self.values.get(row * self.cols..(row + 1) * self.cols).filter(|_| row < self.rows)
    }

    pub fn values(&self) -> &[f32] {
        &self.values
    }

    pub fn into_values(self) -> Vec<f32> {
        self.values
    }
}

/// The feature sizes every grasp and object of one plan share, taken from the first candidate.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shape {
    pub gradients: usize,
    pub embedding: usize,
}

/// Checks the candidates (non-empty, finite, even and equal gradient lengths) and returns the
/// sizes the priors must match.
pub(crate) fn check_candidates(cands: &ObjectFeatures) -> Result<Shape, PlanError> {
    let first = cands.grasps.first().ok_or(PlanError::NoCandidates)?;
    let shape = Shape { gradients: first.gradients.len(), embedding: cands.embedding.len() };
    if !shape.gradients.is_multiple_of(2) {
        return Err(PlanError::OddGradients(shape.gradients));
    }
    check_object(cands, shape, "candidate grasp", "candidate object", 0)?;
    Ok(shape)
}

/// Checks one object against `shape`; grasp indices in errors start at `base`.
pub(crate) fn check_object(
    obj: &ObjectFeatures,
    shape: Shape,
    grasp_what: &'static str,
    object_what: &'static str,
    base: usize,
) -> Result<(), PlanError> {
    if obj.embedding.len() != shape.embedding {
        return Err(PlanError::LengthMismatch {
            what: object_what,
            index: base,
            expected: shape.embedding,
            found: obj.embedding.len(),
        });
    }
    if !obj.embedding.iter().all(|x| x.is_finite()) {
        return Err(PlanError::NonFinite { what: object_what, index: base });
    }
    for (i, g) in obj.grasps.iter().enumerate() {
        if g.gradients.len() != shape.gradients {
            return Err(PlanError::LengthMismatch {
                what: grasp_what,
                index: base + i,
                expected: shape.gradients,
                found: g.gradients.len(),
            });
        }
        if !(g.params.iter().all(|x| x.is_finite()) && g.gradients.iter().all(|x| x.is_finite())) {
            return Err(PlanError::NonFinite { what: grasp_what, index: base + i });
        }
    }
    Ok(())
}

/// Checks the prior objects against the candidates' sizes and their P_F values.
pub(crate) fn check_priors(priors: &[PriorObject], shape: Shape) -> Result<usize, PlanError> {
    let mut total = 0;
    for (o, prior) in priors.iter().enumerate() {
        check_object(&prior.features, shape, "prior grasp", "prior object", total)?;
        let n = prior.features.grasps.len();
        if prior.pf.len() != n {
            return Err(PlanError::LengthMismatch {
                what: "P_F list of prior object",
                index: o,
                expected: n,
                found: prior.pf.len(),
            });
        }
        for (i, &p) in prior.pf.iter().enumerate() {
            if !(0.0..=1.0).contains(&p) {
                return Err(PlanError::BadProbability { index: total + i, value: p });
            }
        }
        total += n;
    }
    Ok(total)
}

/// The `K x K` kernel among the candidates of one object (no shape term: same object).
pub fn candidate_kernel(
    cands: &ObjectFeatures,
    bw: &Bandwidths,
) -> Result<KernelMatrix, PlanError> {
    bw.validate()?;
    check_candidates(cands)?;
    let [wg, wd, _] = bw.weights();
    let g = &cands.grasps;
    let k = g.len();
    let mut values = vec![0.0f32; k * k];
    for i in 0..k {
        values[i * k + i] = 1.0;
        for j in i + 1..k {
            let v = (-GraspDistance::between(&g[i], &g[j]).exponent(wg, wd)).exp() as f32;
            values[i * k + j] = v;
            values[j * k + i] = v;
        }
    }
    KernelMatrix::new(k, k, values)
}

/// The `K x P` kernel between the candidates and every prior grasp (columns: the prior objects
/// in order, each object's grasps in order).
pub fn prior_kernel(
    cands: &ObjectFeatures,
    priors: &[PriorObject],
    bw: &Bandwidths,
) -> Result<KernelMatrix, PlanError> {
    bw.validate()?;
    PriorDistances::new(cands, priors)?.kernel(bw)
}

/// The distances behind [`prior_kernel`], computed once (in parallel over the candidates, in a
/// fixed order) so that the kernel for any bandwidths is one exponential per entry: the study
/// builds several models per object (policies, ablations, bandwidth factors) from the same
/// candidates and priors.
#[derive(Clone, Debug)]
pub struct PriorDistances {
    rows: usize,
    cols: usize,
    dist: Vec<GraspDistance>,
    /// Per column: the index of its prior object.
    object_of: Vec<u32>,
    /// Per prior object: `|phi_s(candidates) - phi_s(prior)|^2`.
    shape_sq: Vec<f64>,
    pf: Vec<f64>,
}

impl PriorDistances {
    /// Validates like [`prior_kernel`] and computes every candidate-prior distance.
    pub fn new(cands: &ObjectFeatures, priors: &[PriorObject]) -> Result<Self, PlanError> {
        use rayon::prelude::*;
        let shape = check_candidates(cands)?;
        let cols = check_priors(priors, shape)?;
        let dist: Vec<Vec<GraspDistance>> = cands
            .grasps
            .par_iter()
            .map(|g| {
                priors
                    .iter()
                    .flat_map(|o| {
                        o.features.grasps.iter().map(move |h| GraspDistance::between(g, h))
                    })
                    .collect()
            })
            .collect();
        let object_of = priors
            .iter()
            .enumerate()
            .flat_map(|(i, o)| std::iter::repeat_n(i as u32, o.pf.len()))
            .collect();
        let shape_sq = priors
            .iter()
            .map(|o| shape_distance_sq(&cands.embedding, &o.features.embedding))
            .collect();
        let pf = priors.iter().flat_map(|o| o.pf.iter().copied()).collect();
        Ok(PriorDistances {
            rows: cands.grasps.len(),
            cols,
            dist: dist.concat(),
            object_of,
            shape_sq,
            pf,
        })
    }

    /// The `K x P` kernel for `bw`: `k = exp(-(min over orders (w_g |dg|^2 + w_d |dd|^2) + w_s |ds|^2))`.
    pub fn kernel(&self, bw: &Bandwidths) -> Result<KernelMatrix, PlanError> {
        bw.validate()?;
        let [wg, wd, ws] = bw.weights();
        let terms: Vec<f64> =
            self.shape_sq.iter().map(|&d| if ws == 0.0 { 0.0 } else { ws * d }).collect();
        let values = self
            .dist
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let o = self.object_of[i % self.cols.max(1)] as usize;
                (-(d.exponent(wg, wd) + terms[o])).exp() as f32
            })
            .collect();
        KernelMatrix::new(self.rows, self.cols, values)
    }

    /// The prior P_F values, column by column.
    pub fn pf(&self) -> &[f64] {
        &self.pf
    }
}

/// The prior Beta parameters `alpha_{l,0} = 1 + sum_p k(l, p) PF_p`,
/// `beta_{l,0} = 1 + sum_p k(l, p) (1 - PF_p)` (paper eq. VI.5) for a `K x P` prior kernel and
/// the `P` prior `P_F` values.
pub fn prior_counts(prior: &KernelMatrix, pf: &[f64]) -> Result<(Vec<f64>, Vec<f64>), PlanError> {
    if pf.len() != prior.cols() {
        return Err(PlanError::LengthMismatch {
            what: "prior P_F list",
            index: 0,
            expected: prior.cols(),
            found: pf.len(),
        });
    }
    if let Some(i) = pf.iter().position(|p| !(0.0..=1.0).contains(p)) {
        return Err(PlanError::BadProbability { index: i, value: pf[i] });
    }
    let mut alpha = Vec::with_capacity(prior.rows());
    let mut beta = Vec::with_capacity(prior.rows());
    for l in 0..prior.rows() {
        let row = &prior.values()[l * prior.cols()..(l + 1) * prior.cols()];
        let (mut a, mut b) = (1.0, 1.0);
        for (&k, &p) in row.iter().zip(pf) {
            let k = k as f64;
            a += k * p;
            b += k * (1.0 - p);
        }
        alpha.push(a);
        beta.push(b);
    }
    Ok((alpha, beta))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_grasp(rng: &mut ChaCha8Rng, grad_len: usize) -> GraspFeatures {
        let mut u = || rng.random::<f64>() * 2.0 - 1.0;
        let center = [0.05 * u(), 0.05 * u(), 0.05 * u()];
        let axis = [u(), u(), u() + 0.1];
        let contacts = [[0.04 * u(), 0.04 * u(), 0.04 * u()], [0.04 * u(), 0.04 * u(), 0.04 * u()]];
        let gradients = (0..grad_len).map(|_| u() as f32).collect();
        GraspFeatures::from_geometry(center, axis, contacts, [0.0, 0.0, 0.01], gradients)
    }

    fn random_object(
        rng: &mut ChaCha8Rng,
        grasps: usize,
        grad_len: usize,
        emb: usize,
    ) -> ObjectFeatures {
        ObjectFeatures {
            embedding: (0..emb).map(|_| rng.random::<f32>()).collect(),
            grasps: (0..grasps).map(|_| random_grasp(rng, grad_len)).collect(),
        }
    }

    /// The kernel written out term by term in f64 over both orders, for comparison.
    fn kernel_reference(
        a: &GraspFeatures,
        ea: &[f32],
        b: &GraspFeatures,
        eb: &[f32],
        bw: &Bandwidths,
    ) -> f64 {
        let d2 = |x: &[f32], y: &[f32]| {
            x.iter().zip(y).map(|(p, q)| (*p as f64 - *q as f64).powi(2)).sum::<f64>()
        };
        let e = |b: &GraspFeatures| {
            d2(&a.params, &b.params) / (2.0 * bw.grasp * bw.grasp)
                + d2(&a.gradients, &b.gradients) / (2.0 * bw.gradient * bw.gradient)
        };
        let s = d2(ea, eb) / (2.0 * bw.shape * bw.shape);
        (-(e(b).min(e(&b.reversed())) + s)).exp()
    }

    #[test]
    fn from_geometry_and_reversal() {
        let g = GraspFeatures::from_geometry(
            [0.01, 0.02, 0.03],
            [0.0, 0.0, 2.0],
            [[0.0, 0.0, 0.05], [0.0, 0.03, -0.04]],
            [0.0, 0.0, 0.0],
            vec![1.0, 2.0, 3.0, 4.0],
        );
        assert_eq!(g.params, [0.01, 0.02, 0.03, 0.0, 0.0, 1.0, 0.05, 0.05]);
        let r = GraspFeatures::from_geometry(
            [0.01, 0.02, 0.03],
            [0.0, 0.0, -1.0],
            [[0.0, 0.03, -0.04], [0.0, 0.0, 0.05]],
            [0.0, 0.0, 0.0],
            vec![3.0, 4.0, 1.0, 2.0],
        );
        assert_eq!(g.reversed().params, r.params); // -0.0 == 0.0
        assert_eq!(g.reversed().gradients, r.gradients);
        assert_eq!(g.reversed().reversed(), g);
    }

    #[test]
    fn axis_reversal_symmetry_is_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let bw = Bandwidths { grasp: 0.08, gradient: 3.0, shape: 0.7 };
        for _ in 0..200 {
            let a = random_grasp(&mut rng, 676);
            let b = random_grasp(&mut rng, 676);
            let (ea, eb): (Vec<f32>, Vec<f32>) = (
                (0..100).map(|_| rng.random()).collect(),
                (0..100).map(|_| rng.random()).collect(),
            );
            let k = kernel(&a, &ea, &b, &eb, &bw);
            assert!((0.0..=1.0).contains(&k));
            assert_eq!(k, kernel(&a, &ea, &b.reversed(), &eb, &bw));
            assert_eq!(k, kernel(&a.reversed(), &ea, &b, &eb, &bw));
            assert_eq!(k, kernel(&a.reversed(), &ea, &b.reversed(), &eb, &bw));
            assert_eq!(k, kernel(&b, &eb, &a, &ea, &bw));
            assert_eq!(kernel(&a, &ea, &a.reversed(), &ea, &bw), 1.0);
            assert_eq!(kernel(&a, &ea, &a, &ea, &bw), 1.0);
            let r = kernel_reference(&a, &ea, &b, &eb, &bw);
            assert!((k - r).abs() <= 1e-5 * r.max(1e-30) + 1e-12, "{k} vs {r}");
        }
    }

    #[test]
    fn reversal_picks_the_nearer_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let a = random_grasp(&mut rng, 16);
        let d = GraspDistance::between(&a, &a.reversed());
        assert_eq!(d.params[1], 0.0);
        assert_eq!(d.gradients[1], 0.0);
        assert!(d.params[0] > 0.0 && d.gradients[0] > 0.0);
        assert_eq!(d.exponent(10.0, 10.0), 0.0);
    }

    #[test]
    fn matrices_match_the_scalar_kernel() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let bw = Bandwidths { grasp: 0.1, gradient: 4.0, shape: 0.5 };
        let cands = random_object(&mut rng, 12, 50, 7);
        let priors: Vec<PriorObject> = (0..3)
            .map(|i| {
                let features = random_object(&mut rng, 5 + i, 50, 7);
                let pf = (0..features.grasps.len()).map(|_| rng.random::<f64>()).collect();
                PriorObject { features, pf }
            })
            .collect();
        let kk = candidate_kernel(&cands, &bw).unwrap();
        for i in 0..12 {
            assert_eq!(kk.get(i, i), Some(1.0));
            for j in 0..12 {
                assert_eq!(kk.get(i, j), kk.get(j, i));
                let want = kernel(
                    &cands.grasps[i],
                    &cands.embedding,
                    &cands.grasps[j],
                    &cands.embedding,
                    &bw,
                );
                assert_eq!(kk.get(i, j).unwrap(), want as f32);
            }
        }
        let kp = prior_kernel(&cands, &priors, &bw).unwrap();
        assert_eq!((kp.rows(), kp.cols()), (12, 5 + 6 + 7));
        let mut col = 0;
        for o in &priors {
            for h in &o.features.grasps {
                for i in 0..12 {
                    let want =
                        kernel(&cands.grasps[i], &cands.embedding, h, &o.features.embedding, &bw);
                    let got = kp.get(i, col).unwrap() as f64;
                    assert!((got - want).abs() <= 1e-7 * want + 1e-30, "{got} vs {want}");
                }
                col += 1;
            }
        }
        // Priors: 1 + sum k PF, 1 + sum k (1 - PF).
        let pf: Vec<f64> = priors.iter().flat_map(|o| o.pf.clone()).collect();
        let (a, b) = prior_counts(&kp, &pf).unwrap();
        for l in 0..12 {
            let sa: f64 = (0..pf.len()).map(|p| kp.get(l, p).unwrap() as f64 * pf[p]).sum();
            let sk: f64 = (0..pf.len()).map(|p| kp.get(l, p).unwrap() as f64).sum();
            assert!((a[l] - 1.0 - sa).abs() < 1e-12);
            assert!((a[l] + b[l] - 2.0 - sk).abs() < 1e-12);
        }
    }

    #[test]
    fn infinite_bandwidth_ignores_a_map() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let a = random_grasp(&mut rng, 8);
        let mut b = random_grasp(&mut rng, 8);
        b.params = a.params;
        let bw = Bandwidths { grasp: 0.1, gradient: f64::INFINITY, shape: f64::INFINITY };
        assert_eq!(kernel(&a, &[0.0], &b, &[1e30], &bw), 1.0);
        let mut far = b.clone();
        far.gradients = vec![f32::MAX; 8];
        assert_eq!(kernel(&a, &[], &far, &[], &bw), 1.0);
    }

    #[test]
    fn bad_inputs_are_clean_errors() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let bw = Bandwidths::default();
        assert_eq!(candidate_kernel(&ObjectFeatures::default(), &bw), Err(PlanError::NoCandidates));
        let mut cands = random_object(&mut rng, 4, 6, 3);
        cands.grasps[2].gradients[1] = f32::NAN;
        assert_eq!(
            candidate_kernel(&cands, &bw),
            Err(PlanError::NonFinite { what: "candidate grasp", index: 2 })
        );
        cands.grasps[2].gradients[1] = 0.0;
        cands.grasps[3].params[0] = f32::INFINITY;
        assert!(matches!(
            candidate_kernel(&cands, &bw),
            Err(PlanError::NonFinite { index: 3, .. })
        ));
        cands.grasps[3].params[0] = 0.0;
        let odd = random_object(&mut rng, 2, 5, 3);
        assert_eq!(candidate_kernel(&odd, &bw), Err(PlanError::OddGradients(5)));
        let bad_bw = Bandwidths { gradient: 0.0, ..bw };
        assert!(matches!(
            candidate_kernel(&cands, &bad_bw),
            Err(PlanError::BadBandwidth { name: "C_d", .. })
        ));
        let nan_bw = Bandwidths { shape: f64::NAN, ..bw };
        assert!(matches!(
            candidate_kernel(&cands, &nan_bw),
            Err(PlanError::BadBandwidth { name: "C_s", .. })
        ));
        let other = random_object(&mut rng, 3, 8, 3);
        let prior = PriorObject { pf: vec![0.5; 3], features: other };
        assert!(matches!(
            prior_kernel(&cands, &[prior], &bw),
            Err(PlanError::LengthMismatch { what: "prior grasp", index: 0, expected: 6, found: 8 })
        ));
        let ok = random_object(&mut rng, 3, 6, 3);
        let prior = PriorObject { pf: vec![0.5, 1.5, 0.5], features: ok.clone() };
        assert_eq!(
            prior_kernel(&cands, &[prior], &bw),
            Err(PlanError::BadProbability { index: 1, value: 1.5 })
        );
        assert_eq!(
            PriorObject::from_counts(ok.clone(), &[(1, 2), (3, 2), (0, 1)]),
            Err(PlanError::BadCounts { index: 1, z: 3, n: 2 })
        );
        let p = PriorObject::from_counts(ok, &[(1, 2), (0, 5), (4, 4)]).unwrap();
        assert_eq!(p.pf, [0.5, 0.0, 1.0]);
        assert!(matches!(
            KernelMatrix::new(2, 3, vec![0.0; 5]),
            Err(PlanError::LengthMismatch { .. })
        ));
    }
}

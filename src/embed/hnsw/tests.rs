//! Tests of the index against brute force, its byte format, and its failure modes.

use super::distance::{l2_sq, l2_sq_lanes};
#[cfg(target_arch = "x86_64")]
use super::distance::{l2_sq_avx2, l2_sq_avx512};
use super::params::{HASH_LEN, HEADER_LEN};
use super::*;

/// A seeded xorshift generator of roughly standard normal values (sum of uniforms).
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn normal(&mut self) -> f32 {
        (0..4).map(|_| self.unit()).sum::<f32>() - 2.0
    }
    fn vector(&mut self, dim: usize) -> Vec<f32> {
        (0..dim).map(|_| self.normal()).collect()
    }
}

fn data(seed: u64, n: usize, dim: usize) -> Vec<(u64, Vec<f32>)> {
    let mut r = Rng(seed);
    (0..n).map(|i| (1000 + 7 * i as u64, r.vector(dim))).collect()
}

fn brute(items: &[(u64, Vec<f32>)], q: &[f32], k: usize) -> Vec<(u64, f32)> {
    let mut all: Vec<(u64, f32)> = items
        .iter()
        .map(|(id, v)| {
            let d: f64 = v.iter().zip(q).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
            (*id, d.sqrt() as f32)
        })
        .collect();
    all.sort_by(|a, b| a.1.total_cmp(&b.1));
    all.truncate(k);
    all
}

fn build(items: &[(u64, Vec<f32>)], dim: usize) -> Index {
    let mut index = Index::new(dim, IndexParams::default());
    for (id, v) in items {
        index.insert(*id, v).unwrap();
    }
    index
}

fn recall(index: &Index, items: &[(u64, Vec<f32>)], queries: &[Vec<f32>], ef: usize) -> f64 {
    let mut hit = 0usize;
    for q in queries {
        let truth: Vec<u64> = brute(items, q, 10).into_iter().map(|x| x.0).collect();
        let found = index.search_with_ef(q, 10, ef);
        assert_eq!(found.len(), 10);
        hit += found.iter().filter(|(id, _)| truth.contains(id)).count();
    }
    hit as f64 / (10 * queries.len()) as f64
}

#[test]
fn kernels_agree_bit_for_bit() {
    let mut r = Rng(3);
    for dim in [1, 7, 15, 16, 17, 31, 32, 100, 129, 512] {
        for scale in [1e-3f32, 1.0, 1e4] {
            let a: Vec<f32> = r.vector(dim).iter().map(|x| x * scale).collect();
            let b: Vec<f32> = r.vector(dim).iter().map(|x| x * scale).collect();
            let exact: f64 = a.iter().zip(&b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
            let lanes = l2_sq_lanes(&a, &b);
            assert!((lanes as f64 - exact).abs() <= 1e-5 * exact, "{dim}: {lanes} vs {exact}");
            assert_eq!(l2_sq(&a, &b).to_bits(), lanes.to_bits());
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: AVX2 is present, checked just above.
                    assert_eq!(unsafe { l2_sq_avx2(&a, &b) }.to_bits(), lanes.to_bits());
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: AVX-512F is present, checked just above.
                    assert_eq!(unsafe { l2_sq_avx512(&a, &b) }.to_bits(), lanes.to_bits());
                }
            }
        }
    }
    assert_eq!(l2_sq(&[], &[]), 0.0);
}

#[test]
fn matches_brute_force_on_a_small_set() {
    let dim = 24;
    let items = data(11, 500, dim);
    let index = build(&items, dim);
    assert_eq!(index.len(), 500);
    let queries: Vec<Vec<f32>> = (0..60).map(|i| Rng(900 + i).vector(dim)).collect();
    assert!(recall(&index, &items, &queries, 200) >= 0.99);
    // Distances are Euclidean (not squared) and agree with brute force.
    let q = &queries[0];
    let truth = brute(&items, q, 10);
    let found = index.search_with_ef(q, 10, 400);
    for ((ti, td), (fi, fd)) in truth.iter().zip(&found) {
        assert_eq!(ti, fi);
        assert!((td - fd).abs() <= 1e-4 * td.max(1.0), "{td} vs {fd}");
    }
    // Every stored vector finds itself first, at distance 0.
    for (id, v) in items.iter().step_by(25) {
        let top = index.search(v, 1);
        assert_eq!(top[0], (*id, 0.0));
    }
}

#[test]
fn batch_insert_finds_the_same_neighbours() {
    let dim = 16;
    let items = data(5, 2000, dim);
    let mut index = Index::new(dim, IndexParams::default());
    index.insert_batch(&items[..1500]).unwrap();
    index.insert_batch(&items[1500..]).unwrap();
    assert_eq!(index.len(), 2000);
    assert_eq!(index.ids(), items.iter().map(|x| x.0).collect::<Vec<_>>());
    let queries: Vec<Vec<f32>> = (0..50).map(|i| Rng(77 + i).vector(dim)).collect();
    assert!(recall(&index, &items, &queries, 200) >= 0.98);
}

#[test]
fn round_trip_gives_identical_results_and_bytes() {
    let dim = 20;
    let items = data(21, 800, dim);
    let index = build(&items, dim);
    let bytes = index.to_bytes();
    let back = Index::from_bytes(&bytes).unwrap();
    assert_eq!(back.len(), index.len());
    assert_eq!(back.ids(), index.ids());
    assert_eq!(back.params(), index.params());
    assert_eq!(back.to_bytes(), bytes);
    for i in 0..40 {
        let q = Rng(500 + i).vector(dim);
        assert_eq!(index.search(&q, 10), back.search(&q, 10));
    }
    for (id, v) in &items {
        assert_eq!(back.vector(*id), Some(v.as_slice()));
    }
    assert_eq!(back.vector(1), None);
}

#[test]
fn same_inserts_give_same_bytes() {
    let items = data(8, 300, 12);
    assert_eq!(build(&items, 12).to_bytes(), build(&items, 12).to_bytes());
}

#[test]
fn grows_after_a_reload() {
    let dim = 16;
    let items = data(31, 1200, dim);
    let first = build(&items[..700], dim);
    let mut index = Index::from_bytes(&first.to_bytes()).unwrap();
    for (id, v) in &items[700..1000] {
        index.insert(*id, v).unwrap();
    }
    index.insert_batch(&items[1000..]).unwrap();
    assert_eq!(index.len(), 1200);
    assert_eq!(index.ids(), items.iter().map(|x| x.0).collect::<Vec<_>>());
    for (id, v) in items.iter().step_by(37) {
        assert_eq!(index.search(v, 1)[0], (*id, 0.0));
    }
    let queries: Vec<Vec<f32>> = (0..50).map(|i| Rng(4000 + i).vector(dim)).collect();
    assert!(recall(&index, &items, &queries, 200) >= 0.98);
    // And once more through bytes.
    let again = Index::from_bytes(&index.to_bytes()).unwrap();
    assert_eq!(again.search(&queries[0], 10), index.search(&queries[0], 10));
}

#[test]
fn empty_index_round_trips_and_grows() {
    let index = Index::new(8, IndexParams::default());
    assert!(index.search(&[0.0; 8], 5).is_empty());
    let mut back = Index::from_bytes(&index.to_bytes()).unwrap();
    assert!(back.is_empty());
    back.insert(9, &[1.0; 8]).unwrap();
    back.insert(10, &[2.0; 8]).unwrap();
    assert_eq!(back.search(&[1.9; 8], 2).iter().map(|x| x.0).collect::<Vec<_>>(), vec![10, 9]);
}

#[test]
fn rejects_bad_items_without_changing_the_index() {
    let mut index = Index::new(4, IndexParams::default());
    index.insert(1, &[0.0, 1.0, 2.0, 3.0]).unwrap();
    assert!(matches!(
        index.insert(2, &[0.0; 3]),
        Err(IndexError::DimensionMismatch { id: 2, expected: 4, found: 3 })
    ));
    assert!(matches!(index.insert(1, &[0.0; 4]), Err(IndexError::DuplicateId(1))));
    assert!(matches!(index.insert(3, &[0.0, f32::NAN, 0.0, 0.0]), Err(IndexError::NonFinite(3))));
    let batch = vec![(4, vec![0.0; 4]), (5, vec![1.0; 4]), (4, vec![2.0; 4])];
    assert!(matches!(index.insert_batch(&batch), Err(IndexError::DuplicateId(4))));
    assert_eq!(index.ids(), vec![1]);
    assert!(index.search(&[f32::NAN; 4], 1).is_empty());
    assert!(index.search(&[0.0; 5], 1).is_empty());
    assert!(matches!(
        Index::try_new(4, IndexParams { m: 1, ..IndexParams::default() }),
        Err(IndexError::InvalidParams(_))
    ));
    assert!(matches!(Index::try_new(0, IndexParams::default()), Err(IndexError::InvalidParams(_))));
}

#[test]
fn corrupt_and_truncated_blobs_are_errors() {
    let dim = 8;
    let index = build(&data(41, 200, dim), dim);
    let bytes = index.to_bytes();
    let mut r = Rng(0x5eed);
    for _ in 0..300 {
        let mut b = bytes.clone();
        let pos = (r.next_u64() % b.len() as u64) as usize;
        b[pos] ^= 1 + (r.next_u64() % 255) as u8;
        assert!(Index::from_bytes(&b).is_err(), "flip at {pos} was accepted");
    }
    for _ in 0..200 {
        let len = (r.next_u64() % bytes.len() as u64) as usize;
        assert!(Index::from_bytes(&bytes[..len]).is_err(), "truncation to {len} was accepted");
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(Index::from_bytes(&longer).is_err());
    assert!(Index::from_bytes(&[]).is_err());
    let mut newer = bytes.clone();
    newer[8] = 2;
    assert!(matches!(
        Index::from_bytes(&newer),
        Err(IndexError::UnsupportedVersion { found: 2, supported: 1 })
    ));
}

/// Re-hashes a modified body so the structural checks, not the checksum, must catch it.
fn rehash(mut b: Vec<u8>) -> Vec<u8> {
    let body = b.len() - HASH_LEN;
    let h = blake3::hash(&b[..body]);
    b[body..].copy_from_slice(h.as_bytes());
    b
}

#[test]
fn crafted_blobs_with_valid_checksums_are_errors() {
    let dim = 8;
    let index = build(&data(42, 100, dim), dim);
    let bytes = index.to_bytes();
    let set = |b: &[u8], at: usize, v: &[u8]| {
        let mut b = b.to_vec();
        b[at..at + v.len()].copy_from_slice(v);
        rehash(b)
    };
    // A huge item count must fail before allocating.
    assert!(Index::from_bytes(&set(&bytes, 28, &u64::MAX.to_le_bytes())).is_err());
    assert!(Index::from_bytes(&set(&bytes, 28, &(1u64 << 31).to_le_bytes())).is_err());
    // Huge dimension, bad m, entry off the top layer, out-of-range level.
    assert!(Index::from_bytes(&set(&bytes, 12, &u32::MAX.to_le_bytes())).is_err());
    assert!(Index::from_bytes(&set(&bytes, 16, &0u32.to_le_bytes())).is_err());
    assert!(Index::from_bytes(&set(&bytes, 36, &100u32.to_le_bytes())).is_err());
    assert!(Index::from_bytes(&set(&bytes, 40, &[15])).is_err());
    let levels = HEADER_LEN + 8 * 100;
    assert!(Index::from_bytes(&set(&bytes, levels, &[200])).is_err());
    // A duplicate id, a NaN component, a link out of range.
    assert!(
        Index::from_bytes(&set(&bytes, HEADER_LEN + 8, &bytes[HEADER_LEN..HEADER_LEN + 8]))
            .is_err()
    );
    let vectors = levels + 100;
    assert!(Index::from_bytes(&set(&bytes, vectors, &f32::NAN.to_le_bytes())).is_err());
    let links = vectors + 4 * dim * 100;
    assert!(Index::from_bytes(&set(&bytes, links + 2, &999u32.to_le_bytes())).is_err());
    assert!(Index::from_bytes(&set(&bytes, links, &u16::MAX.to_le_bytes())).is_err());
    // Seeded random overwrites with a valid checksum: errors or a usable index, never a panic.
    let mut r = Rng(99);
    for _ in 0..300 {
        let mut b = bytes.clone();
        let pos = 8 + (r.next_u64() % (b.len() - 8 - HASH_LEN) as u64) as usize;
        b[pos] = r.next_u64() as u8;
        if let Ok(i) = Index::from_bytes(&rehash(b)) {
            let _ = i.search(&[0.0; 8], 5);
        }
    }
}

#[test]
fn index_is_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Index>();
}

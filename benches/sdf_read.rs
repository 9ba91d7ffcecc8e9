//! Where the time of one grid read goes (`db.sdf(key)` in Python is `Snapshot::sdf` plus the
//! hand-off to numpy, which does not copy), over the grids of a real database, in one run: the
//! read as `decode_grid` did it before (a fresh `bulk::decompress`, then the scalar row loop into
//! a zeroed output, slabs in parallel) part by part, against the current `decode_grid` (a kept
//! zstd context and planes buffer, the SIMD row kernel, an output written once), on one thread
//! and on the rayon pool. Both decodings are checked bit for bit on every grid. Medians in ms.
//! Last, how zstd's time splits between the low-byte and the high-byte plane (row decoding can
//! only start once a slab's high bytes are out, so overlapping it with the decompression could
//! hide at most the second part).
//!
//! ```sh
//! cp dexnet.redb /tmp/copy.redb    # read-only, but keep real files out of benchmarks
//! cargo bench --bench sdf_read -- /tmp/copy.redb [GRIDS] [PASSES]   # default 200 grids, 3 passes
//! ```

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;

use dexnet::pipeline::snapshot::Snapshot;
use dexnet::sdf::compact;
use dexnet::store::{Access, Store};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// `decode_grid` before: one `bulk::decompress` into a fresh buffer, then the rows in parallel
/// into a zeroed output.
fn old_decode(bytes: &[u8], dim: u32, voxel: f64) -> Vec<f32> {
    let row = dim as usize;
    let n = row * row * row;
    let planes = zstd::bulk::decompress(bytes, 2 * n).unwrap();
    let mut out = vec![0f32; n];
    old_rows(&planes, row, voxel as f32, &mut out, true);
    out
}

/// The old row loop (prefix sums into a small buffer, then the values), over every slab.
fn old_rows(planes: &[u8], row: usize, h: f32, out: &mut [f32], parallel: bool) {
    let n = out.len();
    let (lo, hi) = planes.split_at(n);
    let slab = row * row;
    let f = |(o, (l, hh)): (&mut [f32], (&[u8], &[u8]))| {
        let mut codes = vec![0i16; row];
        for ((orow, lrow), hrow) in
            o.chunks_exact_mut(row).zip(l.chunks_exact(row)).zip(hh.chunks_exact(row))
        {
            let mut prev = 0i16;
            for ((c, &a), &b) in codes.iter_mut().zip(lrow).zip(hrow) {
                let z = a as u16 | (b as u16) << 8;
                prev = prev.wrapping_add(((z >> 1) as i16) ^ -((z & 1) as i16));
                *c = prev;
            }
            for (x, &q) in orow.iter_mut().zip(&codes) {
                let a = q.unsigned_abs() as f32;
                let near = a * (1.0 / 64.0);
                let far = 4.0 + (a - 256.0) * 0.5;
                let u = if a <= 256.0 { near } else { far };
                *x = u.copysign(q as f32) * h;
            }
        }
    };
    if parallel {
        out.par_chunks_mut(slab).zip(lo.par_chunks(slab).zip(hi.par_chunks(slab))).for_each(f);
    } else {
        out.chunks_mut(slab).zip(lo.chunks(slab).zip(hi.chunks(slab))).for_each(f);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let Some(path) = args.first().map(PathBuf::from) else {
        eprintln!("usage: cargo bench --bench sdf_read -- DB [GRIDS] [PASSES]");
        std::process::exit(2);
    };
    let grids: usize = args.get(1).map_or(200, |s| s.parse().unwrap());
    let passes: usize = args.get(2).map_or(3, |s| s.parse().unwrap());
    let store = Store::open(&path, Access::Read).unwrap();
    let keys: Vec<String> =
        store.read().unwrap().sdfs().unwrap().keys().unwrap().into_iter().take(grids).collect();
    let snap = Snapshot::open(&path, &path.display().to_string(), None).unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    // (stored bytes, dim, voxel size) of every grid, read once.
    let grids: Vec<(Vec<u8>, u32, f64)> = {
        let r = store.read().unwrap();
        let table = r.sdfs().unwrap();
        keys.iter()
            .map(|k| {
                let g = table.get(k).unwrap().unwrap();
                let rec = g.record().unwrap();
                let dim = rec.params.dim.to_native();
                (rec.values.as_slice().to_vec(), dim, rec.voxel_size.to_native())
            })
            .collect()
    };
    for (k, (bytes, dim, voxel)) in keys.iter().zip(&grids) {
        let before = old_decode(bytes, *dim, *voxel);
        let now = compact::decode_grid(bytes, *dim, *voxel).unwrap();
        assert!(before.iter().zip(&now).all(|(a, b)| a.to_bits() == b.to_bits()), "{k}");
    }

    // Each part is its own loop over every grid, so that one part's allocations and cache misses
    // do not land in another's figure (interleaved per grid, each part measured up to 2x
    // slower); the passes go round all the parts, so a change in the machine's load meets them
    // all alike.
    let parts = [
        "read tx, lookup, validation",
        "before: zstd, fresh context + buffer",
        "now: zstd, kept context + buffer",
        "before: rows, scalar, 1 thread",
        "before: rows, scalar, rayon",
        "before: 4 MB output zeroed + faulted",
        "before: decode_grid (rayon)",
        "now: decode_grid",
        "now: decode_grid, 1-thread pool",
        "now: Snapshot::sdf",
    ];
    let mut dctx = zstd::bulk::Decompressor::new().unwrap();
    let mut planes: Vec<u8> = Vec::new();
    let mut warm: Vec<f32> = Vec::new();
    let mut part = |p: usize, i: usize| -> f64 {
        let (bytes, dim, voxel) = &grids[i];
        let (dim, voxel) = (*dim, *voxel);
        let row = dim as usize;
        let n = row.pow(3);
        let timed = |f: &mut dyn FnMut()| {
            let s = Instant::now();
            f();
            ms(s)
        };
        match p {
            0 => timed(&mut || {
                let r = store.read().unwrap();
                let table = r.sdfs().unwrap();
                let g = table.get(&keys[i]).unwrap().unwrap();
                black_box(g.record().unwrap());
            }),
            1 => {
                let mut v = Vec::new();
                let e = timed(&mut || v = black_box(zstd::bulk::decompress(bytes, 2 * n).unwrap()));
                drop(v);
                e
            }
            2 => {
                planes.resize(2 * n, 0);
                timed(&mut || {
                    dctx.decompress_to_buffer(bytes.as_slice(), &mut planes[..]).unwrap();
                })
            }
            3 | 4 => {
                planes.resize(2 * n, 0);
                dctx.decompress_to_buffer(bytes.as_slice(), &mut planes[..]).unwrap();
                warm.resize(n, 0.0);
                timed(&mut || old_rows(&planes, row, voxel as f32, &mut warm, p == 4))
            }
            5 => {
                let mut z = Vec::new();
                let e = timed(&mut || {
                    z = vec![0f32; n];
                    for p in z.chunks_mut(1024) {
                        p[0] = 1.0;
                    }
                    black_box(&z);
                });
                drop(z);
                e
            }
            6 => {
                let mut v = Vec::new();
                let e = timed(&mut || v = black_box(old_decode(bytes, dim, voxel)));
                drop(v);
                e
            }
            7 => {
                let mut v = Vec::new();
                let e =
                    timed(&mut || v = black_box(compact::decode_grid(bytes, dim, voxel).unwrap()));
                drop(v);
                e
            }
            8 => {
                let mut v = Vec::new();
                let e = one.install(|| {
                    timed(&mut || v = black_box(compact::decode_grid(bytes, dim, voxel).unwrap()))
                });
                drop(v);
                e
            }
            _ => {
                let mut g = None;
                let e = timed(&mut || g = Some(black_box(snap.sdf(&keys[i]).unwrap())));
                drop(g);
                e
            }
        }
    };
    let mut t = vec![Vec::new(); parts.len()];
    for _ in 0..passes {
        for (p, v) in t.iter_mut().enumerate() {
            for i in 0..grids.len() {
                v.push(part(p, i));
            }
        }
    }
    println!(
        "{} grids x {passes} passes, {:.0} KB stored per grid (median), rayon pool of {}",
        keys.len(),
        median(grids.iter().map(|g| g.0.len() as f64).collect()) / 1e3,
        rayon::current_num_threads()
    );
    for (name, v) in parts.iter().zip(t) {
        println!("{name:<40} {:6.3} ms", median(v));
    }
    let s: Vec<_> = grids.iter().map(|(b, d, _)| streamed(b, *d)).collect();
    println!(
        "zstd streamed: low-byte plane out after {:.3} ms of {:.3} ms; {} of {} rows have a \
         high byte other than 0 after their first",
        median(s.iter().map(|x| x.0).collect()),
        median(s.iter().map(|x| x.1).collect()),
        s.iter().map(|x| x.2).sum::<usize>(),
        grids.iter().map(|g| (g.1 as usize).pow(2)).sum::<usize>()
    );
}

/// Streams one grid's frame in 64 KB pieces: (ms until the low-byte plane is out, ms for the
/// whole frame, rows whose high bytes are not all zero after the first). Row decoding could only
/// overlap the part after the first figure.
fn streamed(bytes: &[u8], dim: u32) -> (f64, f64, usize) {
    use std::io::Read;
    let n = (dim as usize).pow(3);
    let mut out = vec![0u8; 2 * n];
    let s = Instant::now();
    let mut d = zstd::stream::read::Decoder::with_buffer(bytes).unwrap();
    let (mut pos, mut lo_done) = (0, 0.0);
    while pos < 2 * n {
        pos += d.read(&mut out[pos..(pos + 65536).min(2 * n)]).unwrap();
        if pos >= n && lo_done == 0.0 {
            lo_done = ms(s);
        }
    }
    let all = ms(s);
    let rows = out[n..].chunks(dim as usize).filter(|r| r[1..].iter().any(|&b| b != 0)).count();
    (lo_done, all, rows)
}

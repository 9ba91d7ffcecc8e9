//! Rebuilding the `hnsw_rs` graph of a loaded index, so it can grow: the snapshot is written
//! in `hnsw_rs`'s own dump format (v4, full mode) into a private temporary directory and reloaded
//! with `HnswIo::load_hnsw` (see the module comment of [`super`] for why it goes this way).

use std::io::{BufWriter, Write};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use hnsw_rs::hnswio::HnswIo;

use super::distance::{EuclideanF32, Graph, l2_sq};
use super::flat::Flat;
use super::params::{IndexError, IndexParams, NB_LAYERS};

// Magic numbers of `hnsw_rs` 0.3 dump files (`hnswio.rs`: MAGICDESCR_4, MAGICLAYER, MAGICPOINT,
// MAGICDATAP). Its files are native-endian.
pub(super) const RS_MAGIC_DESCR_4: u32 = 0x002a_6779;
pub(super) const RS_MAGIC_LAYER: u32 = 0x000a_676f;
pub(super) const RS_MAGIC_POINT: u32 = 0x000a_678f;
pub(super) const RS_MAGIC_DATA: u32 = 0xa67f_0000;
pub(super) const RS_BASENAME: &str = "index";

/// Writes the snapshot as `hnsw_rs` dump files (`index.hnsw.graph`, `index.hnsw.data`) in `dir`.
pub(super) fn write_rs_dump(flat: &Flat, p: &IndexParams, dir: &Path) -> std::io::Result<()> {
    let n = flat.len();
    // hnsw_rs numbers a point by (level, rank within that level), in node order here.
    let mut rank = vec![0i32; n];
    let mut by_level: Vec<Vec<u32>> = vec![Vec::new(); NB_LAYERS];
    for (i, (&l, r)) in flat.levels.iter().zip(rank.iter_mut()).enumerate() {
        *r = by_level[l as usize].len() as i32;
        by_level[l as usize].push(i as u32);
    }
    let file = |ext: &str| std::fs::File::create(dir.join(format!("{RS_BASENAME}.hnsw.{ext}")));
    let mut g = BufWriter::new(file("graph")?);
    let mut d = BufWriter::new(file("data")?);
    // Description. The level scale is the factor hnsw_rs multiplies 1/ln(m) by on reload.
    g.write_all(&RS_MAGIC_DESCR_4.to_ne_bytes())?;
    g.write_all(&[1u8, p.m as u8])?; // full dump mode, max_nb_connection
    g.write_all(&1.0f64.to_ne_bytes())?;
    g.write_all(&[NB_LAYERS as u8])?;
    g.write_all(&p.ef_construction.to_ne_bytes())?;
    g.write_all(&n.to_ne_bytes())?;
    g.write_all(&flat.dim.to_ne_bytes())?;
    for name in [std::any::type_name::<EuclideanF32>(), std::any::type_name::<f32>()] {
        g.write_all(&name.len().to_ne_bytes())?;
        g.write_all(name.as_bytes())?;
    }
    d.write_all(&RS_MAGIC_DATA.to_ne_bytes())?;
    d.write_all(&flat.dim.to_ne_bytes())?;
    // Layers, then the entry point.
    g.write_all(&[NB_LAYERS as u8])?;
    for (l, nodes) in by_level.iter().enumerate() {
        g.write_all(&RS_MAGIC_LAYER.to_ne_bytes())?;
        g.write_all(&nodes.len().to_ne_bytes())?;
        for &i in nodes {
            g.write_all(&RS_MAGIC_POINT.to_ne_bytes())?;
            g.write_all(&(i as usize).to_ne_bytes())?;
            g.write_all(&[l as u8])?;
            g.write_all(&rank[i as usize].to_ne_bytes())?;
            let v = flat.vector(i);
            for layer in 0..NB_LAYERS {
                let links = if layer <= l { flat.links(i, layer as u8) } else { &[] };
                g.write_all(&links.len().to_ne_bytes())?;
                for &nb in links {
                    g.write_all(&(nb as usize).to_ne_bytes())?;
                    g.write_all(&[flat.levels[nb as usize]])?;
                    g.write_all(&rank[nb as usize].to_ne_bytes())?;
                    g.write_all(&l2_sq(v, flat.vector(nb)).sqrt().to_ne_bytes())?;
                }
            }
            d.write_all(&RS_MAGIC_DATA.to_ne_bytes())?;
            d.write_all(&(i as u64).to_ne_bytes())?;
            d.write_all(&((4 * flat.dim) as u64).to_ne_bytes())?;
            for x in v {
                d.write_all(&x.to_ne_bytes())?;
            }
        }
    }
    let e = flat.entry as usize;
    g.write_all(&e.to_ne_bytes())?;
    g.write_all(&[flat.levels[e]])?;
    g.write_all(&rank[e].to_ne_bytes())?;
    g.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    d.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    Ok(())
}

/// Rebuilds a `hnsw_rs` graph holding exactly the snapshot's nodes and links.
pub(super) fn graph_from_flat(flat: &Flat, p: &IndexParams) -> Result<Graph, IndexError> {
    let rebuild = |e: &dyn std::fmt::Display| IndexError::Rebuild(e.to_string());
    let dir = tempfile::Builder::new().prefix("dexnet-hnsw-").tempdir().map_err(|e| rebuild(&e))?;
    write_rs_dump(flat, p, dir.path()).map_err(|e| rebuild(&e))?;
    // hnsw_rs ties the graph's lifetime to the loader (for its optional mmap); leaking the loader
    // is the safe way to get a 'static graph without mmap.
    let io: &'static mut HnswIo = Box::leak(Box::new(HnswIo::new(dir.path(), RS_BASENAME)));
    let loaded = catch_unwind(AssertUnwindSafe(move || {
        let io = io; // moved out, so the closure is FnOnce and the borrow may be 'static
        io.load_hnsw::<f32, EuclideanF32>()
    }));
    let mut g = match loaded {
        Ok(Ok(g)) => g,
        Ok(Err(e)) => return Err(rebuild(&e)),
        Err(_) => return Err(IndexError::Rebuild("hnsw_rs panicked while loading".into())),
    };
    // Loading turns candidate extension on; new graphs (and hence this index) build without it.
    g.set_extend_candidates(false);
    if g.get_nb_point() != flat.len() {
        return Err(IndexError::Rebuild(format!(
            "hnsw_rs loaded {} points, expected {}",
            g.get_nb_point(),
            flat.len()
        )));
    }
    drop(dir);
    Ok(g)
}

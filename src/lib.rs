//! dexnet: a Dex-Net 1.0 grasp dataset as one embedded database.
//!
//! Stages, each its own module (see ARCHITECTURE.md): `mesh` (types, importers, preprocessing),
//! `records` (the on-disk record types per schema version), `store` (redb tables, metadata,
//! migrations), `pipeline` (jobs that read the store, run algorithms and commit), and `cli`.

pub mod cli;
pub mod embed;
pub mod export;
pub mod features;
pub mod grasp;
pub mod gripper;
pub mod keys;
pub mod math;
pub mod mesh;
pub mod pipeline;
pub mod planner;
pub mod quality;
pub mod records;
pub mod sdf;
pub mod serve;
pub mod store;
pub mod viz;

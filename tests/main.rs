//! The integration test binary: every file under `tests/` is a module of this one binary.

mod browser;
mod build;
mod cluster;
mod common;
mod disk_full;
mod export;
mod fcl;
mod first_hour;
mod gripper;
mod hostile;
mod import;
mod migrate;
mod plan;
mod release;
mod schema;
mod sdf;
mod serve;
mod shard;
mod similar;
mod store;
mod tidy;

//! pushpy's controller node (docs/node.md): the robot layer of model §12 at a fixed rate
//! behind Zenoh, with watchdogs and a Foxglove live view. The binary `pushpy-node`
//! (`main.rs`) runs it; the modules are a library so the tests reach them. "model §N" is
//! section N of `docs/model.md`, the equations and conventions the code implements.
//!
//! Layers, bottom to top (a module uses only those before it): `wire`, `clock`, `stats` ->
//! `runtime` -> `config` -> `view` -> the binary. The allocations of the loop are counted by
//! `pushcore::counting`, the allocator every allocation check uses.

pub mod clock;
pub mod stats;
pub mod wire;

pub mod runtime;

pub mod config;

pub mod view;

//! # pushcore
//!
//! The controller of *Reactive Planar Manipulation with Convex Hybrid MPC* (Hogan, Romo Grau,
//! Rodriguez, ICRA 2018): a quasi-static pusher-slider model, nominal trajectories, a
//! velocity-driven plant, a convex MPC for a given contact-mode schedule, the exact search
//! over schedules (the MIQP) and the learned schedule classifier.
//!
//! # Modules
//!
//! Each module uses only modules below it (bottom to top), and only those
//! `tests/architecture.rs` lists for it (a directed acyclic graph, not a chain):
//!
//! error -> counting -> rng -> clock -> outline -> geometry -> model -> goal -> contact -> trajectory -> transition -> task -> plant -> sensing -> estimator -> mpc -> provenance -> mlp -> classifier -> hybrid -> controller -> robot -> sim -> log
//!
//! `tests/architecture.rs` reads every `crate::` path and fails on an edge it does not list;
//! `docs/architecture.md` says what each module may use and know. The equations live in each
//! module's docs and, collected in numbered sections, in `docs/model.md`: a citation
//! "model §N" in this crate means section N of `docs/model.md`.
#![deny(missing_docs)]

pub mod classifier;
pub mod clock;
pub mod contact;
pub mod controller;
pub mod counting;
pub mod error;
pub mod estimator;
pub mod geometry;
pub mod goal;
pub mod hybrid;
pub mod log;
pub mod mlp;
pub mod model;
pub mod mpc;
pub mod outline;
pub mod plant;
pub mod provenance;
pub mod rng;
pub mod robot;
pub mod sensing;
pub mod sim;
pub mod task;
pub mod trajectory;
pub mod transition;

pub use contact::{resolve_velocity, ContactMode};
pub use error::{Error, InputError, Result, SettingsError};
pub use geometry::{Frame, LimitSurface, Located, Shape, Slider, SliderParams, Vertices};
pub use model::{Mode, Model, PusherKind, PusherParams, State};
pub use mpc::{Fallback, Mpc, MpcSettings, QpOutcome, Schedule, ScheduleSource, SolveStatus, StepResult};
pub use nalgebra;
pub use outline::{Face, Outline};
pub use plant::{ContactInfo, Plant, PlantSettings, StepInfo};
pub use trajectory::{nominal, PathTrack, Track, TrackPoint};

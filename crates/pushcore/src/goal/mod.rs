//! Goal poses (model §15): a planner of pushes that brings a polygon slider to a goal pose
//! with a round finger, changing faces when it must, walking the finger around the slider
//! between faces.
//!
//! # One push
//!
//! A finger of radius `r_f` touching face `k` at the point `r` (from the centre of the limit
//! surface), inward normal `n`, tangent `t`, moves the slider by a constant body twist per
//! unit of its normal travel `u` while it follows the contact point, so a push is an arc (the
//! SE(2) exponential of that twist, [`poly::advance`]). With the ellipsoidal limit surface of
//! length `c`, `J = z × r` and `A = I + J Jᵀ / c²`, the force that makes the contact point
//! move with the finger is `f = A⁻¹ n`; outside the friction cone (`|f·t| > μ f·n`) the cone's
//! edge `n ± μ t` is the force. The twist is `k (f, J·f / c²)`, `k = 1 / (f·n + (J·f)(J·n) /
//! c²)` ([`PushGeometry::twist`]); without friction it is `(n, (r × n) / c²) / (1 + (r × n)² /
//! c²)` ([`PushGeometry::twist_frictionless`]).
//!
//! # Two pushes, searched
//!
//! A plan ([`Plan`]) is two pushes `(face, s, u)`. Every sampled contact and length gives the
//! first push's end pose; the poses one push before the goal are computed once per goal; a
//! plan costs its time (transit, pushes, slides, `switch_time` per face change) plus
//! `error_weight` per `0.01 L` of residual error plus `miss_penalty` when the residual exceeds
//! the tolerance. The best `candidates` are refined by bounded Gauss-Newton on their contact
//! points and lengths; between full searches (every `search_every` steps) the last plan is
//! refined from the new pose; a new plan replaces the last only if it saves `hysteresis`.
//!
//! # Where it runs
//!
//! Beside the control loop, at the planner's rate (10-20 Hz): [`GoalPusher::step`] takes the
//! measured slider pose and finger position and returns the finger's reference at the next
//! sample ([`Reference`]). Its scratch is allocated at construction; a step allocates nothing
//! (`tests/goal.rs` counts).
//!
//! Units are the caller's (metres or pixels); poses are `(x, y, θ)` of the outline's frame.
//! The module uses nothing of the crate but its error types.

mod geometry;
mod plan;
pub mod poly;
mod pusher;
mod settings;
mod transit;

pub use geometry::PushGeometry;
pub use pusher::{GoalPusher, Phase, Plan, Pressing, Reference};
pub use settings::Settings;

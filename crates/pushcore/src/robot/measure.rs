//! Measurement to state: the contact geometry of a slider pose and a pusher pose (module
//! docs, "Measurement to state").

use super::*;

/// Contact geometry of a measurement (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEstimate {
    /// Body-frame position of the pusher's reference point `q`.
    pub q: [f64; 2],
    /// Pusher coordinate `p = q.y` (unclamped) [m].
    pub p: f64,
    /// Gap `min_c g_c` [m] (negative: penetrating).
    pub gap: f64,
    /// Bar angle relative to the face `wrap(θ_p - θ)` (0 for the point pusher).
    pub misalignment: f64,
}

/// The contact geometry of slider pose `slider` and pusher pose `pusher` (module docs).
pub fn contact_estimate(
    model: &Model,
    tip_radius: f64,
    slider: &Vector3<f64>,
    pusher: &Vector3<f64>,
) -> ContactEstimate {
    let (s, c) = slider[2].sin_cos();
    let (dx, dy) = (pusher[0] - slider[0], pusher[1] - slider[1]);
    let q = [c * dx + s * dy, -s * dx + c * dy];
    let loc = model.slider().locate_inflated(q, tip_radius);
    let (misalignment, mut gap) = match model.kind() {
        PusherKind::Point => (0.0, loc.gap),
        PusherKind::Line if model.slider().shape() == Shape::Polygon => {
            // Each end's gap against the whole outline; the bar's direction is the face's `d`
            // turned by the misalignment.
            let rel = wrap_angle(pusher[2] - slider[2] - model.slider().face_angle());
            let d = model.slider().frame(0.0).d;
            let (sr, cr) = rel.sin_cos();
            let bar = [cr * d[0] - sr * d[1], sr * d[0] + cr * d[1]];
            let mut g = f64::INFINITY;
            for k in 0..model.n_contacts() {
                let o = model.contact_offset(k);
                g = g.min(model.slider().locate_inflated([q[0] + o * bar[0], q[1] + o * bar[1]], tip_radius).gap);
            }
            (rel, g)
        }
        PusherKind::Line => {
            // Flat faces only (the model refuses a line pusher on a curved slider).
            let ha = 0.5 * model.slider().params().a;
            let rel = wrap_angle(pusher[2] - slider[2]);
            let (sr, _) = rel.sin_cos();
            let mut g = f64::INFINITY;
            for k in 0..model.n_contacts() {
                // In body axes the end point sits at q + R(rel)(0, o).
                let ex = q[0] - sr * model.contact_offset(k);
                g = g.min(-ha - tip_radius - ex);
            }
            (rel, g)
        }
    };
    if !gap.is_finite() {
        gap = f64::INFINITY;
    }
    ContactEstimate { q, p: loc.s, gap, misalignment }
}

//! The learned mode-schedule classifier (model §7): features, symmetry, prediction.
//!
//! The input is the tracking error in the nominal body frame,
//!
//! ```text
//! (x*, u*) = nominal(t)
//! e = [ R(θ*)ᵀ (x - x*, y - y*),  wrap(θ - θ*),  p - p* ]
//! ```
//!
//! On a polygon (model §14) the position error is taken in the path's frame instead,
//! `R(θ* + atan2(n_y, n_x))ᵀ (x - x*, y - y*)` (the nominal body moves along the pushed face's
//! normal `n`, the path's tangent), so that the mirror below is the same for every face. (On the
//! square the two frames coincide; the disk keeps its body frame, in which its models were
//! trained.)
//!
//! **Symmetry.** Mirroring the world about the path tangent maps a counter-clockwise turn to
//! a clockwise one, `(e_x, e_y, e_θ, e_p) → (e_x, -e_y, -e_θ, -e_p)`, and swaps sliding left
//! with sliding right. A network trained with `symmetry = true` only saw inputs from turns
//! with `ω* = v κ <= 0`; on `ω* > 0` the features are mirrored before the network and the
//! predicted labels 1 and 2 swapped back after it. Whether to mirror is a property of the
//! trained network, so it is read from the weights file. A network may also read the turn
//! direction ([`turn`], a fifth input): the classifier of a slider that is not its own mirror
//! image, which has no other way to tell the two turns apart. The mirror is a symmetry of the
//! problem only when the slider is mirror-symmetric about the line through its centre along
//! the path's tangent, with the pushed face mapped onto itself ([`crate::Slider::mirror_symmetric`]):
//! the square, the disk, the T on its bar's long face; not the T on a stem's side.

use crate::geometry::Shape;
use crate::mlp::{Mlp, N_INPUT, N_SEGMENTS};
use crate::model::{wrap_angle, Mode, Model, State};
use crate::trajectory::Track;
use crate::transition::Nominal;

/// The classifier features `e` of state `x` at time `t` (see the module docs).
/// Allocation-free.
pub fn features(model: &Model, track: &Track, t: f64, x: &State) -> [f64; N_INPUT] {
    features_on(model, Nominal::plain(track), t, x)
}

/// [`features`] against a nominal with planned switches.
pub fn features_on(model: &Model, nom: Nominal<'_>, t: f64, x: &State) -> [f64; N_INPUT] {
    let (xs, _) = nom.at(model, t);
    let frame = if model.slider().shape() == Shape::Polygon {
        let n = model.slider().frame(0.0).n;
        xs[2] + n[1].atan2(n[0])
    } else {
        xs[2]
    };
    let (s, c) = frame.sin_cos();
    let dx = x[0] - xs[0];
    let dy = x[1] - xs[1];
    [c * dx + s * dy, -s * dx + c * dy, wrap_angle(x[2] - xs[2]), x[3] - xs[3]]
}

/// Whether the symmetry mirrors the input at `t`: the nominal turn rate `ω* = v κ` is
/// positive.
pub fn mirrors_at(track: &Track, t: f64) -> bool {
    let tp = track.point(t);
    tp.speed * tp.curvature > 0.0
}

/// The turn direction at `t`, the fifth input of a network that reads it
/// ([`crate::mlp::N_FEATURES`]): the sign of the nominal turn rate `ω* = v κ` (1 turning left,
/// -1 right, 0 straight).
pub fn turn(track: &Track, t: f64) -> f64 {
    let tp = track.point(t);
    let w = tp.speed * tp.curvature;
    if w > 0.0 {
        1.0
    } else if w < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `(e_x, e_y, e_θ, e_p) → (e_x, -e_y, -e_θ, -e_p)`. An involution.
pub fn mirror_features(e: &[f64; N_INPUT]) -> [f64; N_INPUT] {
    [e[0], -e[1], -e[2], -e[3]]
}

/// Swaps sliding left and sliding right in every segment. An involution.
pub fn mirror_schedule(s: &[Mode; N_SEGMENTS]) -> [Mode; N_SEGMENTS] {
    s.map(Mode::mirrored)
}

/// A loaded network together with its symmetry setting.
#[derive(Debug, Clone, PartialEq)]
pub struct Classifier {
    mlp: Mlp,
    symmetry: bool,
}

impl Classifier {
    /// Wraps a network; the symmetry is the one it was trained with
    /// ([`crate::mlp::WeightsMeta::symmetry`]).
    pub fn new(mlp: Mlp) -> Self {
        let symmetry = mlp.meta().symmetry;
        Classifier { mlp, symmetry }
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// Whether inputs are mirrored on `ω* > 0`.
    pub fn symmetry(&self) -> bool {
        self.symmetry
    }

    /// The predicted mode schedule for state `x` at time `t`. Allocation-free.
    pub fn predict(&self, model: &Model, track: &Track, t: f64, x: &State) -> [Mode; N_SEGMENTS] {
        self.predict_on(model, Nominal::plain(track), t, x)
    }

    /// [`Classifier::predict`] against a nominal with planned switches (the features are the
    /// error from it; the turn direction and the mirror are the track's).
    pub fn predict_on(&self, model: &Model, nom: Nominal<'_>, t: f64, x: &State) -> [Mode; N_SEGMENTS] {
        let track = nom.track;
        let e = features_on(model, nom, t, x);
        // A network of four inputs reads the error only; one of five the turn direction too
        // (mirrored with the rest).
        if self.symmetry && mirrors_at(track, t) {
            let m = mirror_features(&e);
            mirror_schedule(&self.mlp.predict_features(&[m[0], m[1], m[2], m[3], -turn(track, t)]))
        } else {
            self.mlp.predict_features(&[e[0], e[1], e[2], e[3], turn(track, t)])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PusherKind;
    use crate::trajectory::nominal;
    use proptest::prelude::*;

    fn mode() -> impl Strategy<Value = Mode> {
        (0u8..3).prop_map(|i| Mode::from_index(i).unwrap())
    }

    fn tracks() -> Vec<Track> {
        vec![
            Track::paper(),
            Track::Circle { radius: 0.2, speed: 0.04, ccw: false },
            Track::Line { speed: 0.05, heading: 0.7 },
        ]
    }

    proptest! {
        #[test]
        fn mirroring_features_twice_is_the_identity(e in prop::array::uniform4(-10.0..10.0f64)) {
            prop_assert_eq!(mirror_features(&mirror_features(&e)), e);
        }

        #[test]
        fn mirroring_schedule_twice_is_the_identity(s in prop::array::uniform8(mode())) {
            prop_assert_eq!(mirror_schedule(&mirror_schedule(&s)), s);
        }

        #[test]
        fn features_of_the_nominal_state_are_zero(t in 0.0..80.0f64, k in 0usize..3, line in any::<bool>()) {
            let kind = if line { PusherKind::Line } else { PusherKind::Point };
            let model = Model::paper(kind);
            let track = &tracks()[k];
            let (xs, _) = nominal(&model, track, t);
            let e = features(&model, track, t, &xs);
            prop_assert!(e.iter().all(|v| v.abs() < 1e-12), "e = {:?}", e);
        }

        #[test]
        fn features_are_the_error_in_the_body_frame(
            t in 0.0..40.0f64,
            d in prop::array::uniform4(-0.1..0.1f64),
        ) {
            let model = Model::paper(PusherKind::Point);
            let track = Track::paper();
            let (xs, _) = nominal(&model, &track, t);
            let e = features(&model, &track, t, &(xs + State::from(d)));
            // Rotating the body-frame error back gives the world-frame error.
            let (s, c) = xs[2].sin_cos();
            prop_assert!((c * e[0] - s * e[1] - d[0]).abs() < 1e-12);
            prop_assert!((s * e[0] + c * e[1] - d[1]).abs() < 1e-12);
            prop_assert!((e[2] - d[2]).abs() < 1e-12);
            prop_assert!((e[3] - d[3]).abs() < 1e-12);
        }
    }

    #[test]
    fn mirrors_on_the_counter_clockwise_lobe_only() {
        let track = Track::paper();
        let period = track.period().unwrap();
        assert!(mirrors_at(&track, 0.25 * period));
        assert!(!mirrors_at(&track, 0.75 * period));
        assert!(!mirrors_at(&Track::Line { speed: 0.05, heading: 0.0 }, 1.0));
    }

    #[test]
    fn mirror_schedule_swaps_sliding_directions() {
        let s = [
            Mode::Stick,
            Mode::SlideLeft,
            Mode::SlideRight,
            Mode::Stick,
            Mode::SlideLeft,
            Mode::SlideLeft,
            Mode::SlideRight,
            Mode::Stick,
        ];
        let m = mirror_schedule(&s);
        assert_eq!(m[0], Mode::Stick);
        assert_eq!(m[1], Mode::SlideRight);
        assert_eq!(m[2], Mode::SlideLeft);
    }
}

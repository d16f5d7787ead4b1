//! Polygon sliders (model §14): any outline, pushed on any face. The square given as an
//! outline is the rectangle mirrored (its face 0 runs the other way), the dynamics of a
//! face are those of its frame, the plant resolves the pusher against the whole outline, and
//! the T tracks the 8-track on any of its long faces.

use pushcore::controller::Controller;
use pushcore::nalgebra::Vector3;
use pushcore::rng::Rng;
use pushcore::sim::{Sim, SimSettings};
use pushcore::{
    Model, Mpc, MpcSettings, Outline, Plant, PlantSettings, PusherKind, PusherParams, Shape, SliderParams, State, Track,
};

fn square_outline() -> SliderParams {
    SliderParams::polygon(&Outline::rectangle(0.09, 0.09).unwrap(), 0).unwrap()
}

fn model(slider: SliderParams, kind: PusherKind, mu_p: f64) -> Model {
    Model::new(slider, PusherParams { kind, mu_p, ..Default::default() }).unwrap()
}

/// `(x, y, θ, p)` on the rectangle is `(x, y, θ, -p)` on face 0 of the square's outline, and
/// `u = (f_n, f_t, ṗ)` is `(f_n, -f_t, -ṗ)` there (the tangent runs the other way).
fn mirror_state(x: &State) -> State {
    State::new(x[0], x[1], x[2], -x[3])
}

fn mirror_input(m: &Model, u: &[f64]) -> Vec<f64> {
    let mut v = u.to_vec();
    for c in 0..m.n_contacts() {
        v[m.ft_index(c)] = -u[m.ft_index(c)];
    }
    v[m.pdot_index()] = -u[m.pdot_index()];
    if m.n_contacts() == 2 {
        // The bar's contact at -d_w/2 along d is the one at +d_w/2 along -d.
        v.swap(m.fn_index(0), m.fn_index(1));
        v.swap(m.ft_index(0), m.ft_index(1));
    }
    v
}

#[test]
fn the_square_as_an_outline_is_the_rectangle_mirrored() {
    let mut rng = Rng::new(3);
    for kind in [PusherKind::Point, PusherKind::Line] {
        let (rect, poly) = (Model::paper(kind), model(square_outline(), kind, 0.3));
        assert_eq!(poly.slider().shape(), Shape::Polygon);
        assert!((rect.ls().m_max - poly.ls().m_max).abs() <= 1e-12 * rect.ls().m_max);
        assert!((rect.p_max() - poly.p_max()).abs() <= 1e-15, "{} vs {}", rect.p_max(), poly.p_max());
        for _ in 0..50 {
            let x = State::new(rng.normal(), rng.normal(), rng.normal(), 0.03 * rng.normal().clamp(-1.0, 1.0));
            let u: Vec<f64> = (0..rect.nu()).map(|_| rng.normal()).collect();
            let (fr, fp) = (rect.f(&x, &u), poly.f(&mirror_state(&x), &mirror_input(&rect, &u)));
            let want = mirror_state(&fr);
            assert!((fp - want).abs().max() <= 1e-12, "{kind:?}: {fp} vs {want}");
            let (vr, vp) =
                (rect.pusher_velocity(&x, &u), poly.pusher_velocity(&mirror_state(&x), &mirror_input(&rect, &u)));
            assert!((vr - vp).abs().max() <= 1e-12, "{kind:?}: pusher velocity {vp} vs {vr}");
        }
        for (vx, kappa) in [(0.05, 0.0), (0.05, 1.0 / 0.15), (0.05, -1.0 / 0.15)] {
            let ((pr, ur), (pp, up)) = (rect.nominal_input(vx, kappa, 0.0), poly.nominal_input(vx, kappa, 0.0));
            assert!((pr + pp).abs() <= 1e-12, "{kind:?}: p* {pp} vs {pr}");
            let want = mirror_input(&rect, &ur[..rect.nu()]);
            for (a, b) in up[..rect.nu()].iter().zip(&want) {
                assert!((a - b).abs() <= 1e-9, "{kind:?}: u* {up:?} vs {want:?}");
            }
        }
    }
}

#[test]
fn polygon_jacobians_match_finite_differences() {
    let mut rng = Rng::new(11);
    for face in [0, 3, 5] {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let m = model(SliderParams::tee(face), kind, 0.3);
            for _ in 0..10 {
                let x = State::new(rng.normal(), rng.normal(), rng.normal(), 0.01 * rng.normal());
                let u: Vec<f64> = (0..m.nu()).map(|_| rng.normal()).collect();
                let (ja, jb) = m.jacobians(&x, &u);
                let h = 1e-6;
                for j in 0..4 {
                    let (mut xp, mut xm) = (x, x);
                    xp[j] += h;
                    xm[j] -= h;
                    let col = (m.f(&xp, &u) - m.f(&xm, &u)) / (2.0 * h);
                    assert!((col - ja.column(j)).abs().max() <= 1e-6, "face {face} {kind:?}: ∂f/∂x col {j}");
                }
                for j in 0..m.nu() {
                    let (mut up, mut um) = (u.clone(), u.clone());
                    up[j] += h;
                    um[j] -= h;
                    let col = (m.f(&x, &up) - m.f(&x, &um)) / (2.0 * h);
                    assert!((col - jb.column(j)).abs().max() <= 1e-6, "face {face} {kind:?}: ∂f/∂u col {j}");
                }
            }
        }
    }
}

#[test]
fn the_nominal_moves_the_body_along_the_faces_normal_at_the_paths_turn_rate() {
    for face in [0, 3, 5] {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let m = model(SliderParams::tee(face), kind, 0.3);
            let n = m.slider().frame(0.0).n;
            for kappa in [0.0, 1.0 / 0.3, -1.0 / 0.3] {
                let (p, u) = m.nominal_input(0.05, kappa, 0.0);
                let t = m.twist(p, &u);
                let want = Vector3::new(0.05 * n[0], 0.05 * n[1], 0.05 * kappa);
                assert!((t - want).abs().max() <= 1e-12, "face {face} {kind:?} kappa {kappa}: twist {t} vs {want}");
                // The body's velocity, turned by the heading offset, is the path's direction.
                let off = m.nominal_heading_offset(0.05, kappa);
                let (s, c) = off.sin_cos();
                assert!((c * t[0] - s * t[1] - 0.05).abs() <= 1e-12 && (s * t[0] + c * t[1]).abs() <= 1e-12);
                assert!(m.mode_violation(&u, None) <= 1e-12, "face {face} {kind:?}: nominal outside the cone");
            }
        }
    }
}

#[test]
fn bad_polygon_sliders_are_refused_with_the_reason() {
    let tee = SliderParams::tee(0);
    let cases: Vec<(SliderParams, &str)> = vec![
        (SliderParams { face: 8, ..tee }, "slider.face"),
        (SliderParams { c: -0.01, ..tee }, "slider.c"),
        (SliderParams { c: 0.2, ..tee }, "outside the outline"),
        (SliderParams { vertices: pushcore::Vertices::new(&[[0.0, 0.0], [1.0, 0.0]]).unwrap(), ..tee }, "3 vertices"),
        (
            SliderParams {
                vertices: pushcore::Vertices::new(&[[-0.1, -0.1], [-0.1, 0.1], [0.1, 0.1], [0.1, -0.1]]).unwrap(),
                ..tee
            },
            "clockwise",
        ),
        (
            SliderParams {
                vertices: pushcore::Vertices::new(&[[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]]).unwrap(),
                ..tee
            },
            "centre_of_mass",
        ),
        (SliderParams { face: 1, ..SliderParams::default() }, "polygon"),
    ];
    for (p, what) in cases {
        let e = Model::new(p, PusherParams::default()).unwrap_err().to_string();
        assert!(e.contains(what), "{what}: {e}");
    }
    // A bar longer than the face, and a tip too wide for the short face next to two inner corners.
    let line = PusherParams { kind: PusherKind::Line, line_width: 0.04, ..Default::default() };
    assert!(Model::new(SliderParams::tee(1), line).unwrap_err().to_string().contains("line_width"));
    let fat = PusherParams { radius: 0.025, ..Default::default() };
    assert!(Model::new(SliderParams::tee(2), fat).unwrap_err().to_string().contains("reach"));
    // A round tip narrows a face next to an inner corner, from its side.
    let m = Model::new(SliderParams::tee(3), PusherParams { radius: 0.005, ..Default::default() }).unwrap();
    assert!((m.p_max() - 0.040).abs() <= 1e-12, "{}", m.p_max());
}

#[test]
fn the_serialized_square_and_disk_have_no_polygon_fields() {
    for p in [SliderParams::default(), SliderParams::disk()] {
        let j = serde_json::to_value(p).unwrap();
        for k in ["vertices", "face", "c"] {
            assert!(j.get(k).is_none(), "{k} in {j}");
        }
    }
    let j = serde_json::to_value(SliderParams::tee(3)).unwrap();
    let back: SliderParams = serde_json::from_value(j.clone()).unwrap();
    assert_eq!(back, SliderParams::tee(3), "{j}");
    assert!(serde_json::to_value(PusherParams::default()).unwrap().get("radius").is_none());
}

#[test]
fn the_plant_resolves_the_pusher_against_the_whole_outline() {
    // The tee at the origin; the pusher pushes its bar's end (face 1, normal -x) while the
    // controller's face is the bar's bottom (face 0): the plant moves the T all the same.
    let s = PlantSettings { slider: SliderParams::tee(0), ..Default::default() };
    let m = model(s.slider, PusherKind::Point, 0.3);
    let end = m.slider().params().vertices.as_slice()[1];
    let slider = Vector3::zeros();
    let pusher = Vector3::new(end[0] + 1e-4, end[1] + 0.015, 0.0);
    let mut plant = Plant::with_poses(s, &slider, &pusher).unwrap();
    for _ in 0..50 {
        plant.step(&Vector3::new(-0.05, 0.0, 0.0), 0.01).unwrap();
    }
    let pose = plant.slider_pose();
    assert!(pose[0] < -0.015, "pushed on its end the T moved to {pose}");
    assert!(plant.gap().abs() <= 1e-3, "gap {}", plant.gap());
    // A pusher sliding along face 0 past its end goes round the corner without entering the T.
    let pusher = Vector3::new(0.0, -0.0407143, 0.0);
    let mut plant = Plant::with_poses(s, &slider, &Vector3::new(pusher[0], pusher[1] - 1e-4, 0.0)).unwrap();
    for _ in 0..200 {
        plant.step(&Vector3::new(0.05, 0.01, 0.0), 0.01).unwrap();
        assert!(plant.gap() >= -2e-3, "the pusher entered the T: gap {}", plant.gap());
    }
}

/// The mean position error over the last 5 s of `duration` s of the 8-track at 100 Hz (fom,
/// from the default start offset), and the largest `|p|` reached.
fn late_error(slider: SliderParams, kind: PusherKind, mu_p: f64, track: Track, duration: f64) -> (f64, Sim) {
    let m = model(slider, kind, mu_p);
    let mut s = SimSettings { duration, rate: 100.0, ..SimSettings::default() };
    s.plant.slider = slider;
    s.plant.pusher = *m.pusher();
    let mpc = Mpc::new(m, track.clone(), MpcSettings::default_for(kind)).unwrap();
    let mut sim = Sim::new(Controller::Fom(mpc), track, s).unwrap();
    sim.advance(f64::INFINITY).unwrap();
    let tr = sim.trace();
    let n = tr.len();
    let from = n - (5.0 * 100.0) as usize;
    let late: Vec<f64> =
        (from..n).map(|k| (tr.x[4 * k] - tr.x_star[4 * k]).hypot(tr.x[4 * k + 1] - tr.x_star[4 * k + 1])).collect();
    (late.iter().sum::<f64>() / late.len() as f64, sim)
}

#[test]
fn the_square_as_an_outline_runs_the_rectangles_closed_loop() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let (er, rect) = late_error(SliderParams::default(), kind, 0.3, Track::paper(), 6.0);
        let (ep, poly) = late_error(square_outline(), kind, 0.3, Track::paper(), 6.0);
        let (tr, tp) = (rect.trace(), poly.trace());
        let d = (0..tr.len())
            .map(|k| (0..3).map(|i| (tr.x[4 * k + i] - tp.x[4 * k + i]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        println!("{kind:?}: rectangle {:.4} mm, outline {:.4} mm, largest pose difference {d:.2e}", 1e3 * er, 1e3 * ep);
        assert!(d <= 1e-6, "{kind:?}: the outline's run left the rectangle's by {d}");
    }
}

#[test]
fn the_tee_tracks_the_eight_on_its_long_faces_with_and_without_friction() {
    for (face, mu_p) in [(0, 0.3), (0, 0.0), (3, 0.3), (5, 0.3)] {
        let (e, _) = late_error(SliderParams::tee(face), PusherKind::Point, mu_p, Track::paper(), 12.0);
        println!("tee face {face}, mu_p {mu_p}: last 5 s mean error {:.3} mm", 1e3 * e);
        assert!(e < 1e-3, "tee face {face} mu_p {mu_p}: mean error {e} m over the last 5 s");
    }
}

#[test]
fn the_mirror_symmetry_holds_where_the_slider_is_its_own_mirror_image() {
    use pushcore::Slider;
    // The T on its bar's long face and on the stem's end; not on a side of the stem or bar.
    let symmetric: Vec<usize> =
        (0..8).filter(|&f| Slider::new(SliderParams::tee(f)).unwrap().mirror_symmetric()).collect();
    assert_eq!(symmetric, vec![0, 4]);
    assert!(Slider::default().mirror_symmetric() && Slider::disk().mirror_symmetric());
    assert!(Slider::new(square_outline()).unwrap().mirror_symmetric());
    // On a polygon the classifier's position error is in the path's frame: the nominal
    // shifted along the path's tangent is a pure e_x.
    let m = model(SliderParams::tee(0), PusherKind::Point, 0.3);
    let track = Track::paper();
    for t in [1.0, 10.0, 25.0] {
        let (xs, _) = pushcore::nominal(&m, &track, t);
        let tp = track.point(t);
        let (s, c) = tp.pose[2].sin_cos();
        let x = State::new(xs[0] + 0.01 * c, xs[1] + 0.01 * s, xs[2], xs[3]);
        let e = pushcore::classifier::features(&m, &track, t, &x);
        assert!((e[0] - 0.01).abs() <= 1e-12 && e[1].abs() <= 1e-12, "t {t}: {e:?}");
    }
}

#[test]
fn a_slider_names_its_shipped_models_and_measures_its_area() {
    let tee = SliderParams::tee(3);
    assert_eq!(SliderParams::default().model_name(), "square");
    assert_eq!(SliderParams::disk().model_name(), "disk");
    assert_eq!(tee.model_name(), "tee-face3");
    // An explicit limit surface or another outline is not the shipped T.
    assert_eq!(SliderParams { c: 0.05, ..tee }.model_name(), "polygon");
    assert_eq!(square_outline().model_name(), "polygon");
    // The T: a 4 x 1 bar on a 1 x 3 stem of 3 cm units; the paper's square 9 cm wide.
    assert!((tee.area() - 7.0 * 0.03 * 0.03).abs() < 1e-15);
    assert!((SliderParams::default().area() - 0.09 * 0.09).abs() < 1e-15);
    assert!((square_outline().area() - 0.09 * 0.09).abs() < 1e-15);
    assert!((SliderParams::disk().area() - std::f64::consts::PI * 0.045 * 0.045).abs() < 1e-15);
}

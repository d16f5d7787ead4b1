//! The velocity-driven quasi-static plant (model §8): agreement with the model where the model
//! holds, separation, mismatch, disturbances, bad input and allocation-free stepping.

use approx::assert_relative_eq;
use nalgebra::Vector3;
use proptest::prelude::*;
use pushcore::model::{Input, MAX_NU};
use pushcore::plant::{resolve_velocity, ContactMode, LcpStatus, Plant, PlantSettings};
use pushcore::{Mode, Model, PusherKind, PusherParams, SliderParams, State};

#[global_allocator]
static GLOBAL: pushcore::counting::Counting = pushcore::counting::Counting;

/// Allocations made by this thread while running `f`.
fn allocations_in(f: impl FnOnce()) -> usize {
    pushcore::counting::counted(f).1 as usize
}

// ---------------------------------------------------------------------------------------
// Helpers

fn settings(kind: PusherKind) -> PlantSettings {
    PlantSettings { pusher: PusherParams { kind, ..Default::default() }, ..Default::default() }
}

fn kinds() -> impl Strategy<Value = PusherKind> {
    prop_oneof![Just(PusherKind::Point), Just(PusherKind::Line)]
}

/// An input with normal forces `fns`, tangential forces `alpha_c mu fn_c` and rate `pdot`.
fn input(m: &Model, fns: [f64; 2], alpha: [f64; 2], pdot: f64) -> Input {
    let mut u = [0.0; MAX_NU];
    for c in 0..m.n_contacts() {
        u[m.fn_index(c)] = fns[c];
        u[m.ft_index(c)] = alpha[c] * m.pusher().mu_p * fns[c];
    }
    u[m.pdot_index()] = pdot;
    u
}

fn rk4(m: &Model, x: &State, u: &Input, h: f64) -> State {
    let k1 = m.f(x, u);
    let k2 = m.f(&(x + 0.5 * h * k1), u);
    let k3 = m.f(&(x + 0.5 * h * k2), u);
    let k4 = m.f(&(x + h * k3), u);
    x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
    (a - b).iter().all(|d| d.abs() <= tol * (1.0 + b.amax()))
}

// ---------------------------------------------------------------------------------------
// 1. The instantaneous resolution inverts `Model::pusher_velocity`.

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn resolution_reproduces_sticking_inputs(
        kind in kinds(),
        pose in (-1.0f64..1.0, -1.0f64..1.0, -3.1f64..3.1),
        p_frac in -0.95f64..0.95,
        fns in prop::array::uniform2(0.01f64..1.0),
        alpha in prop::array::uniform2(-0.95f64..0.95),
    ) {
        let m = Model::paper(kind);
        let x = State::new(pose.0, pose.1, pose.2, p_frac * m.p_max());
        let u = input(&m, fns, alpha, 0.0);
        let v = m.pusher_velocity(&x, &u);
        let r = resolve_velocity(&m, &x, &v).unwrap();
        let t = m.twist(x[3], &u);
        prop_assert_eq!(r.status, LcpStatus::Solved);
        prop_assert!(close(&r.twist, &t, 1e-9), "twist {} vs {}", r.twist, t);
        prop_assert!(r.pdot.abs() < 1e-9, "pdot {}", r.pdot);
        for c in 0..m.n_contacts() {
            prop_assert_eq!(r.modes[c], ContactMode::Stick);
            prop_assert!((r.input[c] - u[c]).abs() < 1e-8 * (1.0 + u[c]));
        }
        // The tangential forces may split differently between the line pusher's contacts,
        // but they sum to the same and stay in the cone.
        let ft: f64 = (0..m.n_contacts()).map(|c| r.input[m.ft_index(c)]).sum();
        let ft0: f64 = (0..m.n_contacts()).map(|c| u[m.ft_index(c)]).sum();
        prop_assert!((ft - ft0).abs() < 1e-8);
        prop_assert!(m.mode_violation(&r.input, None) < 1e-9);
    }

    #[test]
    fn resolution_reproduces_sliding_inputs(
        kind in kinds(),
        pose in (-1.0f64..1.0, -1.0f64..1.0, -3.1f64..3.1),
        p_frac in -0.95f64..0.95,
        fns in prop::array::uniform2(0.01f64..1.0),
        left in any::<bool>(),
        speed in 1e-4f64..0.2,
    ) {
        let m = Model::paper(kind);
        let x = State::new(pose.0, pose.1, pose.2, p_frac * m.p_max());
        let s = if left { 1.0 } else { -1.0 };
        let u = input(&m, fns, [s, s], s * speed);
        let v = m.pusher_velocity(&x, &u);
        let r = resolve_velocity(&m, &x, &v).unwrap();
        let t = m.twist(x[3], &u);
        let want = if left { ContactMode::SlideLeft } else { ContactMode::SlideRight };
        prop_assert_eq!(r.status, LcpStatus::Solved);
        prop_assert!(close(&r.twist, &t, 1e-9), "twist {} vs {}", r.twist, t);
        prop_assert!((r.pdot - s * speed).abs() < 1e-9, "pdot {} vs {}", r.pdot, s * speed);
        for c in 0..m.n_contacts() {
            prop_assert_eq!(r.modes[c], want);
            prop_assert!((r.input[m.fn_index(c)] - u[m.fn_index(c)]).abs() < 1e-8);
            prop_assert!((r.input[m.ft_index(c)] - u[m.ft_index(c)]).abs() < 1e-8);
        }
    }

    /// Any finite velocity gives a physically admissible answer: forces in the cone, no
    /// penetration rate, and friction opposing the slip.
    #[test]
    fn resolution_is_admissible_for_any_velocity(
        kind in kinds(),
        p_frac in -1.0f64..1.0,
        v in prop::array::uniform3(-0.3f64..0.3),
    ) {
        let m = Model::paper(kind);
        let x = State::new(0.0, 0.0, 0.0, p_frac * m.p_max());
        let r = resolve_velocity(&m, &x, &Vector3::from(v)).unwrap();
        prop_assert_eq!(r.status, LcpStatus::Solved);
        prop_assert!(m.mode_violation(&r.input, None) < 1e-9);
        for c in 0..m.n_contacts() {
            let (f_n, f_t) = (r.input[m.fn_index(c)], r.input[m.ft_index(c)]);
            match r.modes[c] {
                ContactMode::Separated => prop_assert!(f_n.abs() < 1e-9),
                ContactMode::SlideLeft => prop_assert!((f_t - m.pusher().mu_p * f_n).abs() < 1e-9),
                ContactMode::SlideRight => prop_assert!((f_t + m.pusher().mu_p * f_n).abs() < 1e-9),
                ContactMode::Stick => {}
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Random command sequences (pushing, sliding, separating, a turning bar, pushes): the
    /// LCP always solves, the state stays finite, forces stay in the cone, and no contact
    /// penetrates the face while the pusher has stayed on it (a pusher that slid off the face
    /// and passed beside the slider is pushed back out at a bounded speed).
    #[test]
    fn random_commands_keep_the_plant_sound(
        kind in kinds(),
        p_frac in -1.0f64..1.0,
        mu_p in 0.05f64..1.0,
        cmds in prop::collection::vec(prop::array::uniform3(-0.2f64..0.2), 30),
        kick in prop::array::uniform3(-0.01f64..0.01),
    ) {
        let mut s = settings(kind);
        s.pusher.mu_p = mu_p;
        let m = Model::new(s.slider, s.pusher).unwrap();
        let mut plant = Plant::new(s, &State::new(0.0, 0.0, 0.0, p_frac * m.p_max())).unwrap();
        let mut left_face = false;
        for (i, c) in cmds.iter().enumerate() {
            // Mostly towards the face, so that contact is made often.
            let v = Vector3::new(c[0] + 0.1, c[1], 10.0 * c[2]);
            let info = plant.step(&v, 0.004).unwrap();
            prop_assert_eq!(info.lcp_failures, 0);
            prop_assert!(plant.state().iter().all(|v| v.is_finite()));
            // Within a step the pusher may pass the face's end and come back unnoticed: count
            // coming near the end as leaving.
            left_face |= info.contact.active().iter().any(|c| c.position[1].abs() > 0.04);
            for ct in info.contact.active() {
                prop_assert!(left_face || ct.gap > -1e-6, "gap {}", ct.gap);
                prop_assert!(ct.tangential_force.abs() <= mu_p * ct.normal_force + 1e-9);
            }
            if i == 15 {
                plant.push(kick[0], kick[1], 10.0 * kick[2]).unwrap();
                prop_assert!(plant.contact().active().iter().all(|c| !c.on_face || c.gap > -1e-12));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 2. Integrated: the plant driven by the velocity a sticking input implies follows f(x, u).

/// Runs the plant for 0.2 s with the pusher velocity implied by `u`, re-evaluated every
/// 4 ms at the plant's state (`midpoint = false`) or at the model's prediction of the state
/// half a period ahead (`midpoint = true`), next to RK4 on `f(x, u)`; returns the errors in
/// position, θ and p.
fn plant_vs_model(kind: PusherKind, u: &Input, x0: &State, midpoint: bool) -> (f64, f64, f64) {
    let m = Model::paper(kind);
    let period = 0.004;
    let mut plant = Plant::new(settings(kind), x0).unwrap();
    let mut x = *x0;
    for _ in 0..50 {
        let mut xs = plant.state();
        if midpoint {
            xs += 0.5 * period * m.f(&xs, u);
        }
        let info = plant.step(&m.pusher_velocity(&xs, u), period).unwrap();
        assert_eq!(info.substeps, 4);
        assert_eq!(info.lcp_failures, 0);
        assert_eq!(info.contact.mode(), Some(Mode::Stick), "{kind:?}");
        for _ in 0..4 {
            x = rk4(&m, &x, u, 1e-3);
        }
    }
    assert!((x - x0).xy().norm() > 5e-3, "it moved");
    assert!(plant.gap().abs() < 1e-7, "{kind:?}: gap {}", plant.gap());
    let y = plant.state();
    ((y - x).xy().norm(), (y[2] - x[2]).abs(), (y[3] - x[3]).abs())
}

#[test]
fn plant_follows_the_model_when_sticking() {
    let cases =
        [(PusherKind::Point, [0.2, 0.0], [0.5, 0.0], 0.01), (PusherKind::Line, [0.15, 0.05], [0.4, -0.6], 0.005)];
    for (kind, fns, alpha, p0) in cases {
        let u = input(&Model::paper(kind), fns, alpha, 0.0);
        let x0 = State::new(0.1, -0.2, 0.3, p0);
        // Holding a world velocity for 4 ms while the slider turns is itself an O(period)
        // error (the body-frame command rotates by ω·period) ...
        let (dpos, dth, dp) = plant_vs_model(kind, &u, &x0, false);
        eprintln!("{kind:?} ZOH at the start: |dpos| {dpos:.2e} m, dθ {dth:.2e}, dp {dp:.2e}");
        assert!(dpos < 2e-5 && dth < 3e-4 && dp < 1e-8, "{kind:?}");
        // ... which the midpoint command removes, leaving the plant's own error.
        let (dpos, dth, dp) = plant_vs_model(kind, &u, &x0, true);
        eprintln!("{kind:?} ZOH at the midpoint: |dpos| {dpos:.2e} m, dθ {dth:.2e}, dp {dp:.2e}");
        assert!(dpos < 1e-7 && dth < 1e-6 && dp < 1e-8, "{kind:?}");
    }
}

// ---------------------------------------------------------------------------------------
// 3. Separation and resumed contact.

#[test]
fn pulling_away_separates_and_pushing_back_resumes() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let x0 = State::new(0.2, 0.1, 0.7, 0.01);
        let mut plant = Plant::new(settings(kind), &x0).unwrap();
        let (s, c) = x0[2].sin_cos();
        let inward = Vector3::new(c, s, 0.0) * 0.05; // along the body x axis
        let slider0 = plant.slider_pose();
        let info = plant.step(&(-inward), 0.1).unwrap();
        assert_eq!(plant.slider_pose(), slider0, "{kind:?}: the slider must not move");
        assert!(!info.contact.in_contact());
        assert!(info.contact.active().iter().all(|c| c.mode == ContactMode::Separated));
        assert_relative_eq!(plant.gap(), 0.005, epsilon = 1e-12);
        assert_relative_eq!(plant.state()[3], 0.01, epsilon = 1e-12);
        // Back towards the face: 0.1 s to close the gap, then 0.1 s of pushing.
        let info = plant.step(&inward, 0.1).unwrap();
        assert!(plant.gap() > -1e-9 && plant.gap() < 1e-9, "gap {}", plant.gap());
        let moved0 = (plant.slider_pose() - slider0).xy().norm();
        assert!(moved0 < 1e-9, "{kind:?}: moved {moved0} before contact");
        let _ = info;
        let info = plant.step(&inward, 0.1).unwrap();
        assert!(info.contact.in_contact(), "{kind:?}: contact must resume");
        assert!(info.contact.mode().is_some());
        let moved = (plant.slider_pose() - slider0).xy().norm();
        assert!(moved > 3e-3 && moved < 5.01e-3, "{kind:?}: moved {moved}");
        assert!(plant.gap().abs() < 1e-7);
    }
}

#[test]
fn sliding_off_the_face_releases_the_slider() {
    let mut plant = Plant::new(settings(PusherKind::Point), &State::new(0.0, 0.0, 0.0, 0.04)).unwrap();
    // Mostly tangential: the pusher slides along the face and off its end.
    plant.step(&Vector3::new(0.002, 0.05, 0.0), 0.5).unwrap();
    assert!(plant.state()[3] > 0.045);
    let before = plant.slider_pose();
    let info = plant.step(&Vector3::new(0.01, 0.01, 0.0), 0.1).unwrap();
    assert!(!info.contact.in_contact());
    assert!(!info.contact.contacts[0].on_face);
    assert_eq!(plant.slider_pose(), before);
}

#[test]
fn a_tilted_line_pusher_aligns_the_slider() {
    let s = settings(PusherKind::Line);
    let (ha, o) = (0.045, 0.015);
    let tilt: f64 = 0.1;
    // The lower end point touches the face, the upper one is clear of it.
    let pusher = Vector3::new(-ha - o * tilt.sin(), 0.0, tilt);
    let mut plant = Plant::with_poses(s, &Vector3::zeros(), &pusher).unwrap();
    let c = plant.contact();
    assert!(c.contacts[0].gap.abs() < 1e-12 && c.contacts[1].gap > 2e-3);
    let (sn, cs) = tilt.sin_cos();
    let v = Vector3::new(cs, sn, 0.0) * 0.05;
    let info = plant.step(&v, 0.01).unwrap();
    assert!(info.contact.contacts[0].normal_force > 0.0);
    assert_eq!(info.contact.contacts[1].mode, ContactMode::Separated);
    let info = plant.step(&v, 2.0).unwrap();
    assert!(info.contact.active().iter().all(|c| c.normal_force > 0.0));
    assert!((plant.slider_pose()[2] - tilt).abs() < 1e-6, "θ = {}", plant.slider_pose()[2]);
}

// ---------------------------------------------------------------------------------------
// 4. Plant/controller mismatch.

#[test]
fn lower_plant_friction_turns_sticking_into_sliding() {
    let controller = Model::paper(PusherKind::Point);
    // f_t / f_n = 0.25: inside the controller's cone (mu 0.3), outside mu 0.2.
    let u = [0.2, 0.05, 0.0, 0.0, 0.0];
    let run = |mu_p: f64| {
        let mut s = settings(PusherKind::Point);
        s.pusher.mu_p = mu_p;
        let mut plant = Plant::new(s, &State::new(0.0, 0.0, 0.0, 0.0)).unwrap();
        let mut modes = Vec::new();
        for _ in 0..50 {
            let v = controller.pusher_velocity(&plant.state(), &u);
            modes.push(plant.step(&v, 0.004).unwrap().contact.mode());
        }
        (plant.state(), modes)
    };
    let (same, modes) = run(0.3);
    assert!(same[3].abs() < 1e-6, "p drifted to {}", same[3]);
    assert!(modes.iter().all(|m| *m == Some(Mode::Stick)));
    let (low, modes) = run(0.2);
    assert!(low[3] > 1e-3, "p = {}", low[3]);
    assert!(modes.iter().all(|m| *m == Some(Mode::SlideLeft)));
}

#[test]
fn pressure_distribution_mismatch_changes_the_rotation() {
    let controller = Model::paper(PusherKind::Point);
    let u = [0.2, 0.0, 0.0, 0.0, 0.0];
    let x0 = State::new(0.0, 0.0, 0.0, 0.02);
    let run = |scale: f64| {
        let mut s = settings(PusherKind::Point);
        s.slider.pressure_scale = scale;
        let mut plant = Plant::new(s, &x0).unwrap();
        for _ in 0..50 {
            let v = controller.pusher_velocity(&plant.state(), &u);
            plant.step(&v, 0.004).unwrap();
        }
        plant.state()
    };
    let (same, bigger_c) = (run(1.0), run(1.5));
    // A larger c resists rotation more: the off-centre push turns the slider less.
    assert!(same[2] < 0.0 && bigger_c[2] < 0.0);
    assert!(bigger_c[2].abs() < 0.9 * same[2].abs(), "{} vs {}", bigger_c[2], same[2]);
}

// ---------------------------------------------------------------------------------------
// Disturbances: pushes, latency, noise.

#[test]
fn a_push_moves_the_contact_point_and_never_penetrates() {
    let mut plant = Plant::new(settings(PusherKind::Point), &State::new(0.0, 0.0, 0.0, 0.0)).unwrap();
    plant.push(0.0, 0.01, 0.0).unwrap();
    assert_relative_eq!(plant.state()[3], -0.01, epsilon = 1e-12);
    assert!(plant.gap().abs() < 1e-12);
    // Towards the pusher: shifted back along body x until the face touches.
    plant.push(-0.02, 0.0, 0.2).unwrap();
    assert!(plant.gap().abs() < 1e-12, "gap {}", plant.gap());
    assert_relative_eq!(plant.slider_pose()[2], 0.2, epsilon = 1e-12);
    // Away from the pusher: a gap opens.
    plant.push(0.01, 0.0, 0.0).unwrap();
    assert!(plant.gap() > 0.009);
    assert!(plant.push(f64::NAN, 0.0, 0.0).is_err());
}

#[test]
fn latency_delays_the_command() {
    let mut s = settings(PusherKind::Point);
    s.latency = 0.01;
    let mut plant = Plant::new(s, &State::zeros()).unwrap();
    let v = Vector3::new(0.05, 0.0, 0.0);
    plant.step(&v, 0.008).unwrap();
    assert_eq!(plant.slider_pose(), Vector3::zeros());
    assert_eq!(plant.pusher_pose(), Vector3::new(-0.045, 0.0, 0.0));
    // Now a zero command: the earlier one still takes effect from t = 0.01 to 0.018.
    plant.step(&Vector3::zeros(), 0.012).unwrap();
    assert_relative_eq!(plant.slider_pose()[0], 0.05 * 0.008, epsilon = 1e-12);
    plant.step(&Vector3::zeros(), 0.1).unwrap();
    assert_relative_eq!(plant.slider_pose()[0], 0.05 * 0.008, epsilon = 1e-12);
    assert_relative_eq!(plant.time(), 0.12, epsilon = 1e-12);
}

#[test]
fn measurement_noise_has_the_configured_spread_and_is_seeded() {
    let mut s = settings(PusherKind::Point);
    s.pose_noise_std = [1e-3, 2e-3, 1e-2];
    s.seed = 42;
    let mut a = Plant::new(s, &State::zeros()).unwrap();
    let mut b = Plant::new(s, &State::zeros()).unwrap();
    let n = 20_000;
    let mut sq = [0.0; 3];
    for _ in 0..n {
        let (ma, mb) = (a.measure(), b.measure());
        assert_eq!(ma, mb);
        for i in 0..3 {
            sq[i] += ma[i] * ma[i];
        }
    }
    for i in 0..3 {
        let sd = (sq[i] / n as f64).sqrt();
        assert!((sd / s.pose_noise_std[i] - 1.0).abs() < 0.03, "axis {i}: {sd}");
    }
    assert_eq!(a.state(), State::zeros());
}

// ---------------------------------------------------------------------------------------
// 5. Bad input.

#[test]
fn bad_commands_are_errors_and_change_nothing() {
    let mut plant = Plant::new(settings(PusherKind::Line), &State::zeros()).unwrap();
    let before = (plant.state(), plant.time());
    for cmd in [
        Vector3::new(f64::NAN, 0.0, 0.0),
        Vector3::new(0.0, f64::INFINITY, 0.0),
        Vector3::new(0.0, 0.0, f64::NEG_INFINITY),
    ] {
        assert!(plant.step(&cmd, 0.004).is_err());
    }
    for d in [f64::NAN, -1e-3, f64::INFINITY, 1e6] {
        assert!(plant.step(&Vector3::zeros(), d).is_err());
    }
    assert_eq!((plant.state(), plant.time()), before);
    // A zero duration is fine and does nothing.
    plant.step(&Vector3::x(), 0.0).unwrap();
    assert_eq!((plant.state(), plant.time()), before);
    let m = Model::paper(PusherKind::Line);
    assert!(resolve_velocity(&m, &State::new(0.0, 0.0, f64::NAN, 0.0), &Vector3::zeros()).is_err());
    assert!(resolve_velocity(&m, &State::zeros(), &Vector3::new(f64::NAN, 0.0, 0.0)).is_err());
    assert!(resolve_velocity(&m, &State::new(0.0, 0.0, 0.0, 0.04), &Vector3::zeros()).is_err());
}

#[test]
fn bad_settings_are_rejected() {
    let bad = [
        PlantSettings { dt: 0.0, ..Default::default() },
        PlantSettings { dt: 2e-3, ..Default::default() },
        PlantSettings { dt: f64::NAN, ..Default::default() },
        PlantSettings { pose_noise_std: [0.0, -1e-3, 0.0], ..Default::default() },
        PlantSettings { latency: -0.01, ..Default::default() },
        PlantSettings { latency: 5.0, ..Default::default() },
        PlantSettings { slider: SliderParams { mu_g: 2.0, ..Default::default() }, ..Default::default() },
        PlantSettings {
            pusher: PusherParams { kind: PusherKind::Line, line_width: 0.2, ..Default::default() },
            ..Default::default()
        },
    ];
    for s in bad {
        assert!(s.validate().is_err(), "{s:?}");
        assert!(Plant::new(s, &State::zeros()).is_err());
        assert!(Plant::with_poses(s, &Vector3::zeros(), &Vector3::new(-0.1, 0.0, 0.0)).is_err());
    }
    assert!(PlantSettings::default().validate().is_ok());
    let s = PlantSettings::from_json(r#"{"dt": 5e-4, "pusher": {"kind": "line", "mu_p": 0.2}}"#).unwrap();
    assert_eq!(s.dt, 5e-4);
    assert_eq!(s.pusher.kind, PusherKind::Line);
    assert_eq!(s.latency, 0.0);
    for text in [r#"{"dtt": 5e-4}"#, r#"{"pusher": {"mu": 0.2}}"#, r#"{"dt": "fast"}"#, r#"{"dt": 0.01}"#, "not json"] {
        assert!(PlantSettings::from_json(text).is_err(), "{text}");
    }
    assert!(serde_json::from_str::<PlantSettings>(r#"{"seed": 1, "noise": 0}"#).is_err());
    // Bad initial states.
    let s = settings(PusherKind::Point);
    assert!(Plant::new(s, &State::new(f64::NAN, 0.0, 0.0, 0.0)).is_err());
    assert!(Plant::new(s, &State::new(0.0, 0.0, 0.0, 0.05)).is_err());
    // Penetrating start.
    assert!(Plant::with_poses(s, &Vector3::zeros(), &Vector3::new(-0.04, 0.0, 0.0)).is_err());
}

// ---------------------------------------------------------------------------------------
// 6. No heap allocation in the stepping loop.

#[test]
fn stepping_does_not_allocate() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let mut s = settings(kind);
        s.latency = 0.012;
        s.pose_noise_std = [1e-3, 1e-3, 1e-2];
        let m = Model::new(s.slider, s.pusher).unwrap();
        let (_, u) = m.nominal_input(0.05, 1.0 / 0.15, 0.0);
        let mut plant = Plant::new(s, &State::new(0.0, 0.0, 0.0, 0.0)).unwrap();
        let mut failures = 0;
        let n = allocations_in(|| {
            for i in 0..1000 {
                let x = plant.measure();
                let mut v = m.pusher_velocity(&x, &u);
                if i % 100 == 50 {
                    v = -v; // separate now and then
                }
                if i % 250 == 100 {
                    plant.push(0.002, -0.003, 0.05).unwrap();
                }
                let info = plant.step(&v, 0.004).unwrap();
                failures += info.lcp_failures;
            }
        });
        assert_eq!(n, 0, "{kind:?}: {n} allocations in 1000 steps");
        assert_eq!(failures, 0);
        assert!(plant.state().iter().all(|v| v.is_finite()));
    }
}

// ---------------------------------------------------------------------------------------
// The disk of model §11.

fn disk_settings() -> PlantSettings {
    PlantSettings { slider: SliderParams::disk(), pusher: PusherParams::default(), ..Default::default() }
}

#[test]
fn a_centred_push_moves_the_disk_straight() {
    let mut plant = Plant::new(disk_settings(), &State::new(0.1, 0.2, 0.4, 0.0)).unwrap();
    let (s, c) = 0.4f64.sin_cos();
    let start = plant.slider_pose();
    for _ in 0..250 {
        let info = plant.step(&Vector3::new(0.05 * c, 0.05 * s, 0.0), 0.004).unwrap();
        assert_eq!(info.contact.mode(), Some(Mode::Stick));
    }
    let d = plant.slider_pose() - start;
    // 1 s at 0.05 m/s along body x: no turn, no sideways drift, phi stays 0.
    assert_relative_eq!(d[0] * c + d[1] * s, 0.05, epsilon = 1e-9);
    assert!((-d[0] * s + d[1] * c).abs() < 1e-12 && d[2].abs() < 1e-12, "{d}");
    assert!(plant.state()[3].abs() < 1e-12 && plant.gap().abs() < 1e-9);
}

#[test]
fn an_off_centre_push_turns_the_disk_as_the_model_predicts() {
    let m = Model::disk();
    for phi in [0.3, -0.3, 0.6] {
        let x0 = State::new(0.0, 0.0, 0.0, phi);
        let mut plant = Plant::new(disk_settings(), &x0).unwrap();
        // Pushing along world +x at a contact off the line through the centre.
        let v = Vector3::new(0.05, 0.0, 0.0);
        let r = resolve_velocity(&m, &x0, &v).unwrap();
        let before = plant.slider_pose();
        plant.step(&v, 0.02).unwrap();
        let dth = plant.slider_pose()[2] - before[2];
        assert!(r.twist[2].abs() > 1e-3, "the model predicts a turn at phi = {phi}");
        assert_eq!(dth.signum(), r.twist[2].signum(), "phi {phi}: plant {dth}, model {}", r.twist[2]);
        assert_relative_eq!(dth, r.twist[2] * 0.02, max_relative = 0.05);
        // The contact frame the plant uses is the model's.
        let fr = m.slider().frame(phi);
        assert_relative_eq!(fr.r[0], -0.045 * phi.cos(), epsilon = 1e-15);
    }
}

#[test]
fn a_pusher_leaving_the_disk_releases_it() {
    // Pulled back along -n: separated, the disk stays put.
    let x0 = State::new(0.0, 0.0, 0.0, 0.2);
    let mut plant = Plant::new(disk_settings(), &x0).unwrap();
    let before = plant.slider_pose();
    let info = plant.step(&Vector3::new(-0.05 * 0.2f64.cos(), 0.05 * 0.2f64.sin(), 0.0), 0.1).unwrap();
    assert!(!info.contact.in_contact());
    assert_eq!(plant.slider_pose(), before);
    assert_relative_eq!(plant.gap(), 0.005, epsilon = 1e-9);
    // Beyond the pushable half (|phi| > pi/2) the contact carries no force.
    let x0 = State::new(0.0, 0.0, 0.0, 0.2);
    let mut plant = Plant::new(disk_settings(), &x0).unwrap();
    plant.push(0.0, 0.0, 1.5).unwrap(); // turns the disk under the pusher: phi = 0.2 + 1.5
    assert!(plant.state()[3] > 1.6);
    let before = plant.slider_pose();
    let info = plant.step(&Vector3::new(0.05, 0.0, 0.0), 0.05).unwrap();
    assert!(!info.contact.contacts[0].on_face);
    assert!(!info.contact.in_contact());
    assert_eq!(plant.slider_pose(), before);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn disk_resolution_reproduces_inputs(
        pose in (-1.0f64..1.0, -1.0f64..1.0, -3.1f64..3.1),
        phi in -1.0f64..1.0,
        f_n in 0.01f64..1.0,
        alpha in -0.95f64..0.95,
        slide in prop_oneof![Just(0.0), Just(1.0), Just(-1.0)],
    ) {
        let m = Model::disk();
        let x = State::new(pose.0, pose.1, pose.2, phi);
        let mu = m.pusher().mu_p;
        let (ft, pd) = if slide == 0.0 { (alpha * mu * f_n, 0.0) } else { (slide * mu * f_n, slide * 0.3) };
        let u = [f_n, ft, pd, 0.0, 0.0];
        let v = m.pusher_velocity(&x, &u);
        let r = resolve_velocity(&m, &x, &v).unwrap();
        let t = m.twist(phi, &u);
        prop_assert!(close(&r.twist, &t, 1e-9), "twist {} vs {}", r.twist, t);
        prop_assert!((r.pdot - pd).abs() < 1e-9, "phidot {} vs {pd}", r.pdot);
        prop_assert!((r.input[0] - f_n).abs() < 1e-8 && (r.input[1] - ft).abs() < 1e-8);
    }
}

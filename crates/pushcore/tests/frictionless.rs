//! Frictionless contact (`mu_p = 0`, model §14): the force along the normal, the pusher free
//! to slide along the face, one contact mode. The model, the MPC and the plant at `mu_p = 0`
//! are the limit of small friction, and the closed loop tracks.

use pushcore::controller::Controller;
use pushcore::sim::{Sim, SimSettings};
use pushcore::{
    nominal, Model, Mpc, MpcSettings, Plant, PlantSettings, PusherKind, PusherParams, Schedule, ScheduleSource,
    SliderParams, State, Track,
};

fn model(kind: PusherKind, mu_p: f64) -> Model {
    Model::new(SliderParams::default(), PusherParams { kind, mu_p, ..Default::default() }).unwrap()
}

fn mpc(kind: PusherKind, mu_p: f64) -> Mpc {
    Mpc::new(model(kind, mu_p), Track::paper(), MpcSettings::default_for(kind)).unwrap()
}

#[test]
fn mu_p_zero_is_valid_on_a_flat_face_and_refused_on_a_disk() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        assert!(model(kind, 0.0).frictionless());
        assert!(!model(kind, 0.3).frictionless());
    }
    let disk = Model::new(SliderParams::disk(), PusherParams { mu_p: 0.0, ..Default::default() });
    assert!(disk.unwrap_err().to_string().contains("disk"));
    for bad in [-0.1, f64::NAN, 1.5] {
        let m = Model::new(SliderParams::default(), PusherParams { mu_p: bad, ..Default::default() });
        assert!(m.unwrap_err().to_string().contains("mu_p"), "mu_p = {bad}");
    }
}

#[test]
fn every_source_plans_the_one_mode_the_limit_of_small_friction() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let (mut zero, mut small) = (mpc(kind, 0.0), mpc(kind, 1e-7));
        let t = 3.0;
        let (xs, _) = nominal(zero.model(), zero.track(), t);
        let x = State::new(xs[0] + 0.003, xs[1] - 0.004, xs[2] + 0.05, xs[3] + 0.002);
        let limit = small.plan(t, &x, ScheduleSource::Given(Schedule::RELAXED)).unwrap().clone();
        assert!(limit.status.is_ok());
        for source in [
            ScheduleSource::Family,
            ScheduleSource::STICKING,
            ScheduleSource::Given(Schedule::from_modes([pushcore::Mode::SlideLeft; 8])),
        ] {
            let m = *zero.model();
            let r = zero.plan(t, &x, source).unwrap();
            assert_eq!(r.schedule_used, Some(Schedule::RELAXED), "{kind:?} {source:?}");
            for c in 0..m.n_contacts() {
                assert!(r.u0[m.ft_index(c)].abs() <= 1e-9, "{kind:?}: tangential force {}", r.u0[m.ft_index(c)]);
            }
            let d = (r.command - limit.command).abs().max();
            assert!(d <= 1e-5, "{kind:?} {source:?}: frictionless {} vs mu_p 1e-7 {} ({d})", r.command, limit.command);
        }
    }
}

#[test]
fn the_frictionless_plant_is_the_limit_of_small_friction() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let plant = |mu_p: f64| {
            let s = PlantSettings { pusher: PusherParams { kind, mu_p, ..Default::default() }, ..Default::default() };
            Plant::new(s, &State::new(0.0, 0.0, 0.0, 0.01)).unwrap()
        };
        let (mut zero, mut small) = (plant(0.0), plant(1e-7));
        // Pushing at an angle to the normal: with friction the pusher would drag the face
        // along; without it, it slides along the face.
        let v = pushcore::nalgebra::Vector3::new(0.05, 0.02, 0.0);
        for _ in 0..125 {
            zero.step(&v, 0.004).unwrap();
            small.step(&v, 0.004).unwrap();
        }
        let d = (zero.state() - small.state()).abs().max();
        assert!(d <= 1e-6, "{kind:?}: {} vs {} ({d})", zero.state(), small.state());
        assert!(zero.state()[3] > 0.012, "{kind:?}: the pusher did not slide along the face: {}", zero.state());
    }
}

/// The mean position error over the last 5 s of 10 s of the 8-track at 100 Hz (fom, from the
/// default start offset), with the controller and the plant at `mu_p`.
fn late_error(kind: PusherKind, mu_p: f64) -> f64 {
    let mut s = SimSettings { duration: 10.0, rate: 100.0, ..SimSettings::default() };
    s.plant.pusher = PusherParams { kind, mu_p, ..Default::default() };
    let mut sim = Sim::new(Controller::Fom(mpc(kind, mu_p)), Track::paper(), s).unwrap();
    sim.advance(f64::INFINITY).unwrap();
    let tr = sim.trace();
    let n = tr.len();
    let late: Vec<f64> =
        (n / 2..n).map(|k| (tr.x[4 * k] - tr.x_star[4 * k]).hypot(tr.x[4 * k + 1] - tr.x_star[4 * k + 1])).collect();
    late.iter().sum::<f64>() / late.len() as f64
}

#[test]
fn a_frictionless_pusher_tracks_the_eight() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let (zero, with) = (late_error(kind, 0.0), late_error(kind, 0.3));
        println!("{kind:?}: last 5 s mean error {:.3} mm frictionless, {:.3} mm at mu_p 0.3", 1e3 * zero, 1e3 * with);
        // The point pusher tracks as well as with friction (its nominal needs none); the line
        // pusher keeps to within a few mm, its two normal forces the only moment it has.
        let bound = if kind == PusherKind::Point { 1e-3 } else { 3e-3 };
        assert!(zero < bound, "{kind:?}: mean error {zero} m over the last 5 s");
    }
}

#[test]
fn a_frictionless_learned_controller_needs_no_model() {
    use pushcore::controller::{ControllerKind, ControllerSpec};
    for kind in [PusherKind::Point, PusherKind::Line] {
        let spec = ControllerSpec {
            kind: ControllerKind::Learned,
            slider: SliderParams::default(),
            pusher: PusherParams { kind, mu_p: 0.0, ..Default::default() },
            ..ControllerSpec::default()
        };
        let (mut c, accepted) = spec.build().unwrap();
        assert!(accepted.is_empty());
        let m = c.model();
        let (xs, _) = nominal(&m, &Track::paper(), 2.0);
        let out = c.plan(2.0, &State::new(xs[0], xs[1] + 0.002, xs[2], xs[3])).unwrap();
        assert!(out.command.iter().all(|v| v.is_finite()), "{kind:?}: {:?}", out.command);
    }
}

#[test]
fn the_frictionless_exact_search_solves_one_qp() {
    use pushcore::hybrid::{HybridMpc, SearchSettings};
    let m = model(PusherKind::Point, 0.0);
    let mut h =
        HybridMpc::new(m, Track::paper(), MpcSettings::default_for(PusherKind::Point), SearchSettings::default())
            .unwrap();
    let mut plain = mpc(PusherKind::Point, 0.0);
    let (xs, _) = nominal(&m, &Track::paper(), 4.0);
    let x = State::new(xs[0] + 0.003, xs[1] - 0.002, xs[2] + 0.04, xs[3]);
    let (res, sol) = h.plan_on(4.0, &x, &pushcore::clock::Monotonic).unwrap();
    assert!(sol.search.certified && sol.search.nodes == 1, "{:?}", sol.search);
    assert_eq!(sol.schedule, Some(Schedule::RELAXED));
    let want = plain.plan(4.0, &x, ScheduleSource::Given(Schedule::RELAXED)).unwrap();
    assert!((res.command - want.command).abs().max() <= 1e-12, "{} vs {}", res.command, want.command);
}

//! The closed-loop runner's clock: the sensing model (model §13: frames at the camera's
//! rate, late, lost) and the compute charge (a command takes effect once computed).

use pushcore::controller::Controller;
use pushcore::sensing::SensingSettings;
use pushcore::sim::{ComputeCharge, Sim, SimSettings, Trace};
use pushcore::{Model, Mpc, MpcSettings, PusherKind, Track};

fn fom(kind: PusherKind) -> Controller {
    Controller::Fom(Mpc::new(Model::paper(kind), Track::paper(), MpcSettings::default_for(kind)).unwrap())
}

fn run(kind: PusherKind, s: SimSettings) -> (Trace, Sim) {
    let mut sim = Sim::new(fom(kind), Track::paper(), s).unwrap();
    sim.advance(f64::INFINITY).unwrap();
    (sim.trace().clone(), sim)
}

fn settings(kind: PusherKind, duration: f64) -> SimSettings {
    let mut s = SimSettings { duration, rate: 250.0, ..SimSettings::default() };
    s.plant.pusher.kind = kind;
    s
}

fn last_error(tr: &Trace) -> f64 {
    let k = tr.len() - 1;
    (tr.x[4 * k] - tr.x_star[4 * k]).hypot(tr.x[4 * k + 1] - tr.x_star[4 * k + 1])
}

#[test]
fn a_fixed_charge_of_one_period_is_one_period_of_latency() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let period = 1.0 / 250.0;
        let charged = SimSettings { compute: ComputeCharge::Fixed(period), ..settings(kind, 3.0) };
        let mut late = settings(kind, 3.0);
        late.plant.latency = period;
        let (a, _) = run(kind, charged);
        let (b, _) = run(kind, late);
        assert_eq!(a.len(), b.len());
        let worst = a.x.iter().zip(&b.x).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "{kind:?}: charge and latency differ by {worst}");
        let worst_cmd = a.command.iter().zip(&b.command).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(worst_cmd < 1e-9, "{kind:?}: commands differ by {worst_cmd}");
        assert!(a.deadline.iter().all(|&d| d == 0), "a charge of exactly one period is on time");
        // And the charge is not nothing: the uncharged run differs.
        let (c, _) = run(kind, settings(kind, 3.0));
        assert!(c.x.iter().zip(&a.x).any(|(p, q)| (p - q).abs() > 1e-9));
    }
}

#[test]
fn a_deadline_miss_holds_the_previous_command_until_the_new_one_is_ready() {
    let kind = PusherKind::Point;
    let period = 1.0 / 250.0;
    let s = SimSettings { compute: ComputeCharge::Fixed(1.5 * period), ..settings(kind, 1.0) };
    let (tr, sim) = run(kind, s);
    // Every step overruns, so every other period the controller is still busy.
    let pattern: Vec<u8> = tr.deadline.iter().take(6).copied().collect();
    assert_eq!(pattern, vec![1, 2, 1, 2, 1, 2]);
    let misses = tr.deadline.iter().filter(|&&d| d == 1).count() as u64;
    assert_eq!(sim.deadline_misses(), misses);
    // The built-in plant moves the pusher exactly at the applied velocity, so its
    // displacement over a period says which commands were in effect: over the period of a
    // step computed at t_k (row k), the previous step's command (row k-2) holds throughout;
    // over the next one, half a period of it, then half of step k's.
    let disp = |k: usize, axis: usize| tr.pusher[3 * k + axis] - tr.pusher[3 * (k - 1) + axis];
    for k in (4..200).step_by(2) {
        assert_eq!(tr.deadline[k], 1);
        for axis in 0..2 {
            let held = tr.command[3 * (k - 2) + axis];
            let new = tr.command[3 * k + axis];
            assert!((disp(k, axis) - period * held).abs() < 1e-12, "row {k}: the previous command held");
            let mixed = 0.5 * period * (held + new);
            assert!((disp(k + 1, axis) - mixed).abs() < 1e-12, "row {}: switched when ready", k + 1);
        }
    }
}

#[test]
fn ideal_sensing_is_the_plants_measurement_at_every_step() {
    let kind = PusherKind::Line;
    let (a, _) = run(kind, settings(kind, 2.0));
    let mut s = settings(kind, 2.0);
    s.sensing = SensingSettings::ideal();
    let (b, _) = run(kind, s);
    assert_eq!(a.x, b.x);
    assert!(a.frame_time.iter().zip(&a.t).all(|(f, t)| f == t), "every row's frame is its own instant");
}

#[test]
fn late_and_lost_frames_reach_the_controller_late_or_not_at_all() {
    let kind = PusherKind::Point;
    let mut s = settings(kind, 10.0);
    s.sensing = SensingSettings::realistic();
    let (tr, sim) = run(kind, s);
    let (taken, lost, _) = sim.frame_counts();
    assert!((1190..=1210).contains(&taken), "120 Hz for 10 s: {taken} frames");
    let share = lost as f64 / taken as f64;
    assert!((0.005..0.05).contains(&share), "2 % of the frames lost, got {share}");
    // Every frame the controller used is at least the latency old, at most latency plus a
    // few camera periods (losses) old.
    for (t, f) in tr.t.iter().zip(&tr.frame_time).skip(10) {
        let age = t - f;
        assert!((0.010 - 1e-9..0.010 + 0.05).contains(&age), "frame age {age} at t = {t}");
    }
    // It still tracks (family of modes, noise and latency of a lab's motion capture).
    assert!(last_error(&tr) < 0.005, "final error {}", last_error(&tr));
}

#[test]
fn sensing_noise_is_seeded() {
    let kind = PusherKind::Point;
    let mut s = settings(kind, 1.0);
    s.sensing = SensingSettings::noisy();
    let (a, _) = run(kind, s.clone());
    let (b, _) = run(kind, s.clone());
    assert_eq!(a.x_meas, b.x_meas);
    s.sensing.seed += 1;
    let (c, _) = run(kind, s);
    assert_ne!(a.x_meas, c.x_meas);
}

#[test]
fn bad_sensing_and_charge_settings_are_refused() {
    let kind = PusherKind::Point;
    let mut s = settings(kind, 1.0);
    s.sensing.drop_rate = 1.0;
    assert!(Sim::new(fom(kind), Track::paper(), s).is_err());
    let s = SimSettings { compute: ComputeCharge::Fixed(f64::NAN), ..settings(kind, 1.0) };
    assert!(Sim::new(fom(kind), Track::paper(), s).is_err());
    let s = SimSettings { compute: ComputeCharge::Fixed(-1e-3), ..settings(kind, 1.0) };
    assert!(Sim::new(fom(kind), Track::paper(), s).is_err());
}

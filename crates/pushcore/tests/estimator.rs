//! The offset-free estimator: convergence of `d` on the model with a known disturbance (with
//! and without noise), latency compensation, bad frames, resets, settings.

use pushcore::counting::{self, Counting};
use pushcore::estimator::{
    CameraFrame, CommandStatus, Estimator, EstimatorSettings, FrameStatus, ResetReason, COMMAND_CAPACITY,
};
use pushcore::model::wrap_angle;
use pushcore::nalgebra::Vector3;
use pushcore::rng::Rng;
use pushcore::{resolve_velocity, Model, PusherKind, State};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The truth: the controller's model plus `D(θ) d`, integrated at 0.5 ms (midpoint), with a
/// command that pushes at a constant body-frame velocity.
struct Truth {
    model: Model,
    x: State,
    d: [f64; 4],
}

impl Truth {
    fn rate(&self, x: &State, v: &Vector3<f64>) -> State {
        let r = resolve_velocity(&self.model, x, v).expect("finite, on the face");
        let (s, c) = x[2].sin_cos();
        let (bx, by) = (r.twist[0] + self.d[0], r.twist[1] + self.d[1]);
        State::new(c * bx - s * by, s * bx + c * by, r.twist[2] + self.d[2], r.pdot + self.d[3])
    }
    fn advance(&mut self, v: &Vector3<f64>, dt: f64) {
        let n = (dt / 5e-4).round().max(1.0) as usize;
        let h = dt / n as f64;
        for _ in 0..n {
            let k1 = self.rate(&self.x, v);
            let xm = self.x + k1 * (0.5 * h);
            self.x += self.rate(&xm, v) * h;
        }
    }
    /// World command for body velocity `vb` at the true heading.
    fn command(&self, vb: [f64; 2]) -> Vector3<f64> {
        let (s, c) = self.x[2].sin_cos();
        Vector3::new(c * vb[0] - s * vb[1], s * vb[0] + c * vb[1], 0.0)
    }
    fn pusher(&self) -> [f64; 2] {
        let fr = self.model.slider().frame(self.x[3]);
        let (s, c) = self.x[2].sin_cos();
        [self.x[0] + c * fr.r[0] - s * fr.r[1], self.x[1] + s * fr.r[0] + c * fr.r[1]]
    }
    /// A frame of the current truth with noise `(σ_s, σ_θ, σ_p)`.
    fn frame(&self, t: f64, noise: [f64; 3], rng: &mut Rng) -> CameraFrame {
        let q = self.pusher();
        CameraFrame {
            time: t,
            slider: Vector3::new(
                self.x[0] + noise[0] * rng.normal(),
                self.x[1] + noise[0] * rng.normal(),
                self.x[2] + noise[1] * rng.normal(),
            ),
            pusher: Vector3::new(q[0] + noise[2] * rng.normal(), q[1] + noise[2] * rng.normal(), self.x[2]),
        }
    }
}

const TRUE_D: [f64; 4] = [-0.002, 0.001, 0.01, 0.0];
const PERIOD: f64 = 0.004;

struct Run {
    /// Mean of `d` over the second half.
    d_mean: [f64; 4],
    /// Time at which `d_ω` first reaches 63 % of its final mean.
    t63: f64,
    /// RMS position error of the estimate handed to the controller, second half.
    rms_pos: f64,
    est: Estimator,
}

/// Pushes for `duration` seconds with commands every 4 ms; a frame of sample time `t_k` is
/// taken every `frame_every` periods and delivered `delay` periods later (sample time
/// intact); the estimate is asked for at each control time.
fn run(kind: PusherKind, settings: EstimatorSettings, noise: [f64; 3], delay: usize, duration: f64) -> Run {
    let model = Model::paper(kind);
    let mut truth = Truth { model, x: State::new(0.0, 0.0, 0.2, 0.004), d: TRUE_D };
    let mut est = Estimator::new(model, settings).unwrap();
    let mut rng = Rng::new(0x2545F4914F6CDD1D);
    let steps = (duration / PERIOD).round() as usize;
    let mut queue: Vec<CameraFrame> = Vec::new();
    let mut history = Vec::new();
    let (mut se, mut ne) = (0.0, 0usize);
    for k in 0..steps {
        let t = k as f64 * PERIOD;
        queue.push(truth.frame(t, noise, &mut rng));
        if queue.len() > delay {
            let f = queue.remove(0);
            est.update(&f, true);
        }
        if let Some(e) = est.estimate(t) {
            history.push((t, e.disturbance));
            if t > 0.5 * duration {
                se += (e.state[0] - truth.x[0]).powi(2) + (e.state[1] - truth.x[1]).powi(2);
                ne += 1;
            }
        }
        let v = truth.command([0.05, 0.0]);
        est.record_command(t, &v, true);
        truth.advance(&v, PERIOD);
    }
    let second: Vec<_> = history.iter().filter(|(t, _)| *t > 0.5 * duration).collect();
    let mut d_mean = [0.0; 4];
    for (_, d) in &second {
        for j in 0..4 {
            d_mean[j] += d[j] / second.len() as f64;
        }
    }
    let t63 = history.iter().find(|(_, d)| d[2] >= 0.63 * d_mean[2]).map_or(f64::NAN, |(t, _)| *t);
    Run { d_mean, t63, rms_pos: (se / ne.max(1) as f64).sqrt(), est }
}

#[test]
fn disturbance_converges_noiseless_and_under_noise() {
    // With the pose's process noise small (the filter trusts the model), every component of
    // `d` is recovered; the point pusher's default lets the slider position follow its frames
    // (`position_noise` 1e-2, chosen in closed loop: docs/realtime.md), so a translational
    // offset is only partly taken as `d` (the integral action of the MPC takes the rest), while
    // `d_ω` is still recovered.
    for kind in [PusherKind::Point, PusherKind::Line] {
        let default = EstimatorSettings::default_for(kind);
        let trusting = EstimatorSettings { position_noise: 1e-4, contact_noise: 1e-4, ..default };
        for s in [trusting, default] {
            check_convergence(kind, s, s.position_noise <= 1e-4);
        }
    }
}

fn check_convergence(kind: PusherKind, s: EstimatorSettings, full: bool) {
    {
        let clean = run(kind, s, [0.0; 3], 0, 20.0);
        let noisy = run(kind, s, [1e-3, 0.022, 2e-4], 0, 20.0);
        println!(
            "{kind:?} (position_noise {}): noiseless d = {:?} (t63 {:.2} s), 1 mm d = {:?}, counters {:?}",
            s.position_noise,
            clean.d_mean,
            clean.t63,
            noisy.d_mean,
            noisy.est.counters()
        );
        // The identifiable combination: d_ω and the kinematically tied d_x, d_y + d_p.
        assert!((clean.d_mean[2] - TRUE_D[2]).abs() < 0.05 * TRUE_D[2].abs(), "{:?}", clean.d_mean);
        for j in 0..4 {
            let tol = if j == 2 { 5e-4 } else { 1e-4 };
            if full || j == 2 {
                assert!((clean.d_mean[j] - TRUE_D[j]).abs() < tol, "{kind:?} noiseless d = {:?}", clean.d_mean);
            }
        }
        if !full {
            // The part of the translational offset it takes, with the right sign.
            for j in 0..2 {
                assert!(clean.d_mean[j] * TRUE_D[j] > 0.0, "{kind:?} noiseless d = {:?}", clean.d_mean);
            }
        }
        assert!(clean.t63 > 0.1 && clean.t63 < 3.0, "t63 = {}", clean.t63);
        // Under 1 mm noise: active (never switched off), and its steady value within 30 %.
        assert!(noisy.d_mean[2] != 0.0);
        assert!(
            (noisy.d_mean[2] - clean.d_mean[2]).abs() <= 0.3 * clean.d_mean[2].abs(),
            "{kind:?}: {:?} vs {:?}",
            noisy.d_mean,
            clean.d_mean
        );
        let c = noisy.est.counters();
        assert_eq!(c.resets, 1, "{c:?}");
        assert!(c.rejected * 100 <= c.frames, "{c:?}");
    }
}

/// Time for `d_ω` to reach 63 % of a step in the true disturbance applied after 10 s at
/// `d = 0` (the filter in its steady state).
fn step_response(kind: PusherKind, noise: [f64; 3]) -> f64 {
    let model = Model::paper(kind);
    let mut truth = Truth { model, x: State::new(0.0, 0.0, 0.2, 0.004), d: [0.0; 4] };
    let mut est = Estimator::new(model, EstimatorSettings::default_for(kind)).unwrap();
    let mut rng = Rng::new(11);
    for k in 0..(20.0 / PERIOD) as usize {
        let t = k as f64 * PERIOD;
        if k == (10.0 / PERIOD) as usize {
            truth.d = TRUE_D;
        }
        est.update(&truth.frame(t, noise, &mut rng), true);
        if t > 10.0 && est.estimate(t).unwrap().disturbance[2] >= 0.63 * TRUE_D[2] {
            return t - 10.0;
        }
        let v = truth.command([0.05, 0.0]);
        est.record_command(t, &v, true);
        truth.advance(&v, PERIOD);
    }
    f64::INFINITY
}

#[test]
fn steady_state_time_constant_follows_the_setting() {
    for (kind, tau) in [(PusherKind::Point, 1.0), (PusherKind::Line, 0.3)] {
        let t63 = step_response(kind, [0.0; 3]);
        println!("{kind:?}: 63 % of a step in d after {t63:.3} s (time_constant {tau} s)");
        assert!(t63 > 0.5 * tau && t63 < 1.5 * tau, "{kind:?}: {t63}");
    }
}

#[test]
fn latency_compensation_reduces_the_state_error() {
    let kind = PusherKind::Point;
    let on = EstimatorSettings::default_for(kind);
    let off = EstimatorSettings { latency_compensation: false, ..on };
    let noise = [5e-4, 0.01, 2e-4];
    // 10 ms latency: a frame taken every 4 ms arrives 3 periods (12 ms) later, sample time
    // intact, so frames at 0, 4, 8 ms are 12 ms old when used.
    let a = run(kind, on, noise, 3, 10.0);
    let b = run(kind, off, noise, 3, 10.0);
    let z = run(kind, on, noise, 0, 10.0);
    println!("rms position error: compensated {:.3e}, not {:.3e}, no delay {:.3e}", a.rms_pos, b.rms_pos, z.rms_pos);
    assert!(a.rms_pos < 0.5 * b.rms_pos);
    assert!(a.rms_pos < 1.5 * z.rms_pos);
}

fn frame(t: f64, x: [f64; 4]) -> CameraFrame {
    let (s, c) = x[2].sin_cos();
    CameraFrame {
        time: t,
        slider: Vector3::new(x[0], x[1], x[2]),
        pusher: Vector3::new(x[0] - 0.045 * c - s * x[3], x[1] - 0.045 * s + c * x[3], x[2]),
    }
}

#[test]
fn bad_frames_each_have_a_documented_behaviour() {
    let model = Model::paper(PusherKind::Point);
    // A filter that trusts its model (small process noise on the pose), so that an 8 mm frame
    // lies outside the gate.
    let s = EstimatorSettings { position_noise: 1e-4, ..EstimatorSettings::default() };
    let mut est = Estimator::new(model, s).unwrap();
    assert!(est.estimate(0.0).is_none());
    let v = Vector3::new(0.05, 0.0, 0.0);
    assert_eq!(est.record_command(0.0, &v, true), CommandStatus::Recorded);
    assert_eq!(est.update(&frame(0.0, [0.0, 0.0, 0.0, 0.0]), true), FrameStatus::Initialized);
    for k in 1..5 {
        est.record_command(k as f64 * PERIOD, &v, true);
    }
    assert_eq!(est.update(&frame(0.004, [2e-4, 0.0, 0.0, 0.0]), true), FrameStatus::Updated);
    // Duplicate and out of order: ignored, the filter unchanged.
    let before = est.snapshot();
    assert_eq!(est.update(&frame(0.004, [5e-3, 0.0, 0.0, 0.0]), true), FrameStatus::Duplicate);
    assert_eq!(est.update(&frame(0.002, [5e-3, 0.0, 0.0, 0.0]), true), FrameStatus::OutOfOrder);
    let nan = CameraFrame { slider: Vector3::new(f64::NAN, 0.0, 0.0), ..frame(0.008, [0.0; 4]) };
    assert_eq!(est.update(&nan, true), FrameStatus::NonFinite);
    assert_eq!(est.update(&CameraFrame { time: f64::INFINITY, ..frame(0.0, [0.0; 4]) }, true), FrameStatus::NonFinite);
    let after = est.snapshot();
    assert_eq!(before.z, after.z);
    assert_eq!(before.t, after.t);
    // Missing frames: the estimate predicts with the commands, the filter does not move.
    let e = est.estimate(0.016).unwrap();
    assert!((e.state[0] - 0.004 * 0.05 * 3.0 - after.z[0]).abs() < 1e-4, "{e:?}");
    assert!((e.age - 0.012).abs() < 1e-12);
    assert_eq!(est.snapshot().z, after.z);
    // Asked for a time before the filter's: the filter's state.
    assert_eq!(est.estimate(0.0).unwrap().state[0], after.z[0]);
    assert!(est.estimate(f64::NAN).is_none());
    // A late frame (sample time between filter and now) is used normally.
    assert_eq!(est.update(&frame(0.012, [6e-4, 0.0, 0.0, 0.0]), true), FrameStatus::Updated);
    // Commands out of order or non-finite are ignored.
    assert_eq!(est.record_command(0.001, &v, true), CommandStatus::OutOfOrder);
    assert_eq!(est.record_command(f64::NAN, &v, true), CommandStatus::NonFinite);
    assert_eq!(est.record_command(0.02, &Vector3::new(f64::NAN, 0.0, 0.0), true), CommandStatus::NonFinite);
    assert_eq!(est.record_command(0.016, &v, true), CommandStatus::Replaced);
    let c = *est.counters();
    assert_eq!((c.frames, c.updated, c.duplicates, c.out_of_order, c.non_finite), (7, 2, 1, 1, 2));
    assert_eq!(c.commands_ignored, 3);
    // An outlier (inside reset_jump, outside the gate) is rejected; many in a row reset.
    let mut st = Vec::new();
    for k in 0..8 {
        let t = 0.016 + 0.004 * k as f64;
        est.record_command(t, &v, true);
        st.push(est.update(&frame(t, [8e-3, 8e-3 * 0.0, 0.0, 0.0]), true));
    }
    println!("{st:?}");
    assert_eq!(st[0], FrameStatus::Rejected);
    assert!(st.contains(&FrameStatus::Reset(ResetReason::Outliers)));
    // Out of contact: re-initialised from the frame; after reset(): the next frame.
    assert_eq!(est.update(&frame(0.1, [0.01, 0.0, 0.0, 0.0]), false), FrameStatus::Reset(ResetReason::NoContact));
    est.reset();
    assert!(est.estimate(0.1).is_none());
    assert_eq!(est.update(&frame(0.104, [0.01, 0.0, 0.0, 0.0]), true), FrameStatus::Reset(ResetReason::Requested));
    // Overflow of the command ring without frames: the history is incomplete, the next
    // frame re-initialises.
    for k in 0..(COMMAND_CAPACITY + 10) {
        est.record_command(0.2 + k as f64 * PERIOD, &v, true);
    }
    assert!(est.counters().commands_overwritten > 0);
    assert!(!est.estimate(1.0).unwrap().history_complete);
    assert_eq!(est.update(&frame(1.0, [0.04, 0.0, 0.0, 0.0]), true), FrameStatus::Reset(ResetReason::History));
    // Wild but finite frames never panic.
    for (k, x) in [[1e6, -1e6, 1e3, 5.0], [0.0, 0.0, -1e9, -1e3], [1e300, 0.0, 0.0, 0.0]].iter().enumerate() {
        let _ = est.update(&frame(2.0 + k as f64, *x), true);
        let _ = est.estimate(2.5 + k as f64);
    }
}

#[test]
fn a_push_resets_the_disturbance() {
    let kind = PusherKind::Point;
    let model = Model::paper(kind);
    let mut truth = Truth { model, x: State::new(0.0, 0.0, 0.2, 0.004), d: TRUE_D };
    let mut est = Estimator::new(model, EstimatorSettings::default()).unwrap();
    let mut rng = Rng::new(7);
    let mut pushed = None;
    for k in 0..1500 {
        let t = k as f64 * PERIOD;
        if k == 1000 {
            let d = est.estimate(t).unwrap().disturbance;
            assert!(d[2] > 0.5 * TRUE_D[2], "{d:?}");
            truth.x[1] += 0.02;
        }
        let st = est.update(&truth.frame(t, [5e-4, 0.01, 2e-4], &mut rng), true);
        if k == 1000 {
            pushed = Some(st);
            assert_eq!(est.estimate(t).unwrap().disturbance, [0.0; 4]);
            assert!((est.estimate(t).unwrap().state[1] - truth.x[1]).abs() < 3e-3);
        }
        let v = truth.command([0.05, 0.0]);
        est.record_command(t, &v, true);
        truth.advance(&v, PERIOD);
    }
    assert_eq!(pushed, Some(FrameStatus::Reset(ResetReason::Jump)));
    assert_eq!(est.counters().resets_jump, 1);
    // And it converges again.
    assert!(est.estimate(6.0).unwrap().disturbance[2] > 0.3 * TRUE_D[2]);
}

#[test]
fn disabled_passes_the_newest_frame_through() {
    let model = Model::paper(PusherKind::Point);
    let mut est = Estimator::new(model, EstimatorSettings::off()).unwrap();
    assert_eq!(est.update(&frame(0.0, [0.01, 0.02, 0.1, 0.005]), true), FrameStatus::Passthrough);
    let e = est.estimate(0.05).unwrap();
    assert_eq!(e.disturbance, [0.0; 4]);
    assert!((e.state - State::new(0.01, 0.02, 0.1, 0.005)).norm() < 1e-12);
    assert_eq!(est.update(&frame(0.0, [0.0; 4]), true), FrameStatus::Duplicate);
}

#[test]
fn disk_contact_coordinate_is_an_angle() {
    let model = Model::disk();
    let s = EstimatorSettings { tip_radius: 0.005, ..Default::default() };
    let mut est = Estimator::new(model, s).unwrap();
    let phi: f64 = 0.3;
    let th: f64 = 0.4;
    let rr = 0.045 + 0.005;
    let q = [-rr * phi.cos(), rr * phi.sin()];
    let (sn, cs) = th.sin_cos();
    let f = CameraFrame {
        time: 0.0,
        slider: Vector3::new(0.1, 0.2, th),
        pusher: Vector3::new(0.1 + cs * q[0] - sn * q[1], 0.2 + sn * q[0] + cs * q[1], 0.0),
    };
    assert_eq!(est.update(&f, true), FrameStatus::Initialized);
    assert!((est.estimate(0.0).unwrap().state[3] - phi).abs() < 1e-12);
    // Pushing it: the prediction follows, the update keeps phi.
    let v = Vector3::new(0.03 * th.cos(), 0.03 * th.sin(), 0.0);
    est.record_command(0.0, &v, true);
    let e = est.estimate(0.1).unwrap();
    assert!(e.state.iter().all(|x| x.is_finite()) && (e.state[0] - 0.1).hypot(e.state[1] - 0.2) > 1e-3);
    assert!(wrap_angle(e.state[3] - phi).abs() < 0.2);
}

#[test]
fn settings_are_validated_and_unknown_keys_rejected() {
    assert!(EstimatorSettings::default().validate().is_ok());
    assert!(EstimatorSettings::default_for(PusherKind::Line).validate().is_ok());
    assert_eq!(EstimatorSettings::default_for(PusherKind::Line).time_constant, 0.3);
    for bad in [
        EstimatorSettings { sigma_slider_pos: 0.0, ..Default::default() },
        EstimatorSettings { sigma_slider_angle: f64::NAN, ..Default::default() },
        EstimatorSettings { time_constant: 0.001, ..Default::default() },
        EstimatorSettings { max_substep: 0.02, ..Default::default() },
        EstimatorSettings { gate: -1.0, ..Default::default() },
        EstimatorSettings { position_noise: -1.0, ..Default::default() },
        EstimatorSettings { initial_disturbance_std: [0.0, f64::INFINITY, 0.0, 0.0], ..Default::default() },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
        assert!(Estimator::new(Model::paper(PusherKind::Point), bad).is_err());
    }
    let s = EstimatorSettings::from_json(r#"{"sigma_slider_pos": 0.001, "latency_compensation": false}"#).unwrap();
    assert_eq!(s.sigma_slider_pos, 0.001);
    assert!(!s.latency_compensation);
    assert_eq!(s.gate, EstimatorSettings::default().gate);
    assert!(EstimatorSettings::from_json(r#"{"sigma_slider_pos_typo": 0.001}"#).is_err());
    assert!(EstimatorSettings::from_json(r#"{"rate": -3}"#).is_err());
    let mut est = Estimator::new(Model::paper(PusherKind::Point), EstimatorSettings::default()).unwrap();
    assert!(est.set_settings(EstimatorSettings { rate: 0.0, ..Default::default() }).is_err());
    assert_eq!(est.settings().rate, 250.0);
}

#[test]
fn no_allocation_after_construction() {
    let model = Model::paper(PusherKind::Line);
    let truth = Truth { model, x: State::new(0.0, 0.0, 0.2, 0.004), d: TRUE_D };
    let mut est = Estimator::new(model, EstimatorSettings::default_for(PusherKind::Line)).unwrap();
    let mut rng = Rng::new(3);
    let frames: Vec<CameraFrame> =
        (0..300).map(|k| truth.frame(k as f64 * PERIOD, [5e-4, 0.01, 2e-4], &mut rng)).collect();
    let v = truth.command([0.05, 0.0]);
    let ((), n, _) = counting::counted(|| {
        for (k, f) in frames.iter().enumerate() {
            est.record_command(f.time, &v, true);
            // 10 ms late, a frame every other period, every kind of bad frame now and then.
            if k % 2 == 0 {
                est.update(&frames[k.saturating_sub(3)], true);
            }
            if k % 50 == 0 {
                est.update(&CameraFrame { time: f64::NAN, ..*f }, true);
                est.update(f, k % 100 == 0);
                est.reset();
            }
            let _ = est.estimate(f.time);
            let _ = est.snapshot();
        }
    });
    assert_eq!(n, 0, "{n} allocations");
    assert!(est.counters().updated > 50);
}

#[test]
fn the_default_estimator_follows_the_camera_and_the_mpc() {
    use pushcore::geometry::Shape;
    use pushcore::mpc::MpcSettings;
    use pushcore::sensing::SensingSettings;
    for kind in [PusherKind::Point, PusherKind::Line] {
        let of = MpcSettings::default_for(kind);
        let paper = MpcSettings::paper(kind);
        // A controller that does not know its camera: on with the offset-free MPC, off for paper.
        assert_eq!(of.default_estimator(), Some(EstimatorSettings::default_for(kind)));
        assert_eq!(paper.default_estimator(), None);
        // A simulated run: none with the ideal camera on the square and the disk, told the camera
        // otherwise.
        assert_eq!(of.estimator_for_camera(&SensingSettings::ideal(), 250.0, Shape::Rectangle), None);
        assert_eq!(of.estimator_for_camera(&SensingSettings::ideal(), 250.0, Shape::Disk), None);
        assert!(of.estimator_for_camera(&SensingSettings::ideal(), 250.0, Shape::Polygon).is_some());
        assert_eq!(paper.estimator_for_camera(&SensingSettings::ideal(), 250.0, Shape::Polygon), None);
        assert_eq!(paper.estimator_for_camera(&SensingSettings::realistic(), 250.0, Shape::Rectangle), None);
        let e = of.estimator_for_camera(&SensingSettings::realistic(), 250.0, Shape::Rectangle).expect("on");
        assert_eq!((e.sigma_slider_pos, e.sigma_slider_angle, e.sigma_pusher_pos, e.rate), (5e-4, 0.01, 2e-4, 120.0));
        assert_eq!(e.time_constant, EstimatorSettings::default_for(kind).time_constant);
        // The plant's own pose noise makes an ideal camera a noisy one.
        let cam = SensingSettings::ideal().with_plant_noise([1e-3, 0.0, 0.02]);
        assert!(!cam.is_ideal());
        let e = of.estimator_for_camera(&cam, 250.0, Shape::Rectangle).expect("on");
        assert_eq!((e.sigma_slider_pos, e.sigma_slider_angle, e.rate), (1e-3, 0.02, 250.0));
        // The floors keep an almost perfect camera's filter well posed.
        let e = EstimatorSettings::default()
            .told_camera(&SensingSettings { latency: 0.01, ..SensingSettings::ideal() }, 100.0);
        assert_eq!((e.sigma_slider_pos, e.sigma_slider_angle, e.sigma_pusher_pos, e.rate), (1e-4, 2e-3, 1e-4, 100.0));
    }
}

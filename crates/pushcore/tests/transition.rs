//! Planned lobe switches (model §16) in closed loop: the disk crosses the 8-track's first
//! lobe switch on the built-in plant closer to the path with the planned nominal than with the
//! sticking nominal's heading step. The sticking controller (one QP a step) keeps it short;
//! the planned switch needs no slide.

use pushcore::controller::Controller;
use pushcore::geometry::SliderParams;
use pushcore::sim::{Sim, SimSettings, Trace};
use pushcore::{Model, Mpc, MpcSettings, PusherKind, Track};

/// Largest position error [m] from the switch to 4 s after it.
fn after_switch(plan_switches: bool) -> f64 {
    let model = Model::disk();
    let settings = MpcSettings { plan_switches, ..MpcSettings::default_for(PusherKind::Point) };
    let ctrl = Controller::Stick(Mpc::new(model, Track::paper(), settings).unwrap());
    let ts = 0.5 * Track::paper().period().unwrap();
    let mut s = SimSettings { duration: ts + 4.0, rate: 250.0, ..SimSettings::default() };
    s.plant.slider = SliderParams::disk();
    let tr: Trace = Sim::new(ctrl, Track::paper(), s).unwrap().run().unwrap();
    (0..tr.len())
        .filter(|&k| tr.t[k] >= ts)
        .map(|k| (tr.x[4 * k] - tr.x_star[4 * k]).hypot(tr.x[4 * k + 1] - tr.x_star[4 * k + 1]))
        .fold(0.0, f64::max)
}

#[test]
fn the_disk_crosses_a_planned_switch_closer_to_the_path() {
    // The two runs on the two cores.
    let planned = std::thread::spawn(|| after_switch(true));
    let stepped = after_switch(false);
    let planned = planned.join().unwrap();
    println!("largest error after the switch: planned {:.3} mm, stepped {:.3} mm", 1e3 * planned, 1e3 * stepped);
    assert!(planned < 0.5 * stepped, "planned {planned}, stepped {stepped}");
    assert!(planned < 2e-3);
}

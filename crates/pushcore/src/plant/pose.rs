//! The SE(2) exponential that moves the slider by its body twist over a substep.

use nalgebra::Vector3;

/// Moves `pose` by the exact SE(2) exponential of body twist `t` over `h`.
pub(super) fn integrate_pose(pose: &mut Vector3<f64>, t: &Vector3<f64>, h: f64) {
    let phi = t[2] * h;
    let (vx, vy) = (t[0] * h, t[1] * h);
    // sin φ / φ and (1 - cos φ) / φ, by their series near 0.
    let (sc, cc) = if phi.abs() < 1e-4 {
        let p2 = phi * phi;
        (1.0 - p2 / 6.0, phi * (0.5 - p2 / 24.0))
    } else {
        (phi.sin() / phi, (1.0 - phi.cos()) / phi)
    };
    let (dx, dy) = (sc * vx - cc * vy, cc * vx + sc * vy);
    let (s, c) = pose[2].sin_cos();
    pose[0] += c * dx - s * dy;
    pose[1] += s * dx + c * dy;
    pose[2] += phi;
}

//! The node's messages on the wire (docs/node.md): little-endian CDR, a 4-byte encapsulation
//! header then the fields at their natural alignment, fixed size. Decoding never panics:
//! a message of another size, header or version is an error the caller counts.

use thiserror::Error;

/// CDR little-endian encapsulation header.
pub const CDR_LE: [u8; 4] = [0, 1, 0, 0];
/// The version of every message.
pub const VERSION: u32 = 1;
/// Bytes of a [`Measurement`] on the wire.
pub const MEASUREMENT_LEN: usize = 72;
/// Bytes of a [`Command`] on the wire.
pub const COMMAND_LEN: usize = 88;
/// Bytes of a [`Goal`] on the wire.
pub const GOAL_LEN: usize = 56;
/// [`Goal::action`]: back to the track (the pose and tolerances are not read).
pub const GOAL_CLEAR: u32 = 0;
/// [`Goal::action`]: bring the slider to the goal pose.
pub const GOAL_SET: u32 = 1;
/// Segments in a command's schedule.
pub const SCHEDULE_LEN: usize = 8;
/// A schedule entry with no mode (relaxed, or no schedule).
pub const NO_MODE: u8 = 255;
/// Bit of [`Measurement::flags`]: the slider pose is valid.
pub const SLIDER_VALID: u32 = 1;
/// Bit of [`Measurement::flags`]: the pusher pose is valid.
pub const PUSHER_VALID: u32 = 2;

/// Why a message was not decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum WireError {
    /// Not the message's size.
    #[error("{got} bytes, expected {expected}")]
    Size { got: usize, expected: usize },
    /// Not the CDR little-endian header.
    #[error("not a CDR little-endian message")]
    Header,
    /// Another version of the message.
    #[error("version {0}, expected {VERSION}")]
    Version(u32),
}

/// A timestamped measurement of the slider and the pusher (robot -> node).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The sender's counter.
    pub seq: u32,
    /// Sample time on the sender's clock [s].
    pub stamp: f64,
    /// Slider pose `(x, y, θ)` (world).
    pub slider: [f64; 3],
    /// Pusher reference point and bar angle `(x, y, θ_p)` (world).
    pub pusher: [f64; 3],
    /// [`SLIDER_VALID`] | [`PUSHER_VALID`].
    pub flags: u32,
}

/// A command (node -> robot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The node's counter.
    pub seq: u32,
    /// Stamp of the measurement the command answers (NaN: none).
    pub stamp: f64,
    /// Node clock when published [s].
    pub sent: f64,
    /// Time on the nominal trajectory [s].
    pub track_time: f64,
    /// Pusher velocity `(vx, vy, ω)` (world).
    pub velocity: [f64; 3],
    /// The step's compute time [s].
    pub compute_time: f64,
    /// Phase code (docs/node.md).
    pub phase: u32,
    /// Limit bits.
    pub limited: u32,
    /// Deadline misses so far.
    pub misses: u32,
    /// Mode per MPC segment ([`NO_MODE`]: none).
    pub schedule: [u8; SCHEDULE_LEN],
}

/// A goal for the slider, or back to the track (anyone -> node).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// The sender's counter (the node's status names the last one it answered).
    pub seq: u32,
    /// Goal pose `(x, y, θ)` of the slider (world) [m, m, rad].
    pub goal: [f64; 3],
    /// `(position [m], angle [rad])` tolerances (0: the node's configured ones).
    pub tolerance: [f64; 2],
    /// [`GOAL_SET`] or [`GOAL_CLEAR`].
    pub action: u32,
}

/// Payload offsets are counted from the end of the header.
const H: usize = 4;

fn u32_at(b: &[u8], off: usize) -> u32 {
    let mut w = [0u8; 4];
    w.copy_from_slice(&b[H + off..H + off + 4]);
    u32::from_le_bytes(w)
}

fn f64_at(b: &[u8], off: usize) -> f64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[H + off..H + off + 8]);
    f64::from_le_bytes(w)
}

fn put_u32(b: &mut [u8], off: usize, v: u32) {
    b[H + off..H + off + 4].copy_from_slice(&v.to_le_bytes());
}

fn put_f64(b: &mut [u8], off: usize, v: f64) {
    b[H + off..H + off + 8].copy_from_slice(&v.to_le_bytes());
}

fn check(b: &[u8], expected: usize) -> Result<(), WireError> {
    if b.len() != expected {
        return Err(WireError::Size { got: b.len(), expected });
    }
    if b[..4] != CDR_LE {
        return Err(WireError::Header);
    }
    match u32_at(b, 0) {
        VERSION => Ok(()),
        v => Err(WireError::Version(v)),
    }
}

impl Measurement {
    /// Decodes a measurement.
    ///
    /// # Errors
    /// Another size, header or version.
    pub fn decode(b: &[u8]) -> Result<Self, WireError> {
        check(b, MEASUREMENT_LEN)?;
        Ok(Self {
            seq: u32_at(b, 4),
            stamp: f64_at(b, 8),
            slider: [f64_at(b, 16), f64_at(b, 24), f64_at(b, 32)],
            pusher: [f64_at(b, 40), f64_at(b, 48), f64_at(b, 56)],
            flags: u32_at(b, 64),
        })
    }

    /// Encodes the measurement.
    pub fn encode(&self) -> [u8; MEASUREMENT_LEN] {
        let mut b = [0u8; MEASUREMENT_LEN];
        b[..4].copy_from_slice(&CDR_LE);
        put_u32(&mut b, 0, VERSION);
        put_u32(&mut b, 4, self.seq);
        put_f64(&mut b, 8, self.stamp);
        for i in 0..3 {
            put_f64(&mut b, 16 + 8 * i, self.slider[i]);
            put_f64(&mut b, 40 + 8 * i, self.pusher[i]);
        }
        put_u32(&mut b, 64, self.flags);
        b
    }
}

impl Command {
    /// Encodes the command.
    pub fn encode(&self) -> [u8; COMMAND_LEN] {
        let mut b = [0u8; COMMAND_LEN];
        b[..4].copy_from_slice(&CDR_LE);
        put_u32(&mut b, 0, VERSION);
        put_u32(&mut b, 4, self.seq);
        put_f64(&mut b, 8, self.stamp);
        put_f64(&mut b, 16, self.sent);
        put_f64(&mut b, 24, self.track_time);
        for i in 0..3 {
            put_f64(&mut b, 32 + 8 * i, self.velocity[i]);
        }
        put_f64(&mut b, 56, self.compute_time);
        put_u32(&mut b, 64, self.phase);
        put_u32(&mut b, 68, self.limited);
        put_u32(&mut b, 72, self.misses);
        b[H + 76..H + 84].copy_from_slice(&self.schedule);
        b
    }

    /// Decodes a command.
    ///
    /// # Errors
    /// Another size, header or version.
    pub fn decode(b: &[u8]) -> Result<Self, WireError> {
        check(b, COMMAND_LEN)?;
        let mut schedule = [0u8; SCHEDULE_LEN];
        schedule.copy_from_slice(&b[H + 76..H + 84]);
        Ok(Self {
            seq: u32_at(b, 4),
            stamp: f64_at(b, 8),
            sent: f64_at(b, 16),
            track_time: f64_at(b, 24),
            velocity: [f64_at(b, 32), f64_at(b, 40), f64_at(b, 48)],
            compute_time: f64_at(b, 56),
            phase: u32_at(b, 64),
            limited: u32_at(b, 68),
            misses: u32_at(b, 72),
            schedule,
        })
    }
}

impl Goal {
    /// Decodes a goal (its values are checked by the node, not here).
    ///
    /// # Errors
    /// Another size, header or version.
    pub fn decode(b: &[u8]) -> Result<Self, WireError> {
        check(b, GOAL_LEN)?;
        Ok(Self {
            seq: u32_at(b, 4),
            goal: [f64_at(b, 8), f64_at(b, 16), f64_at(b, 24)],
            tolerance: [f64_at(b, 32), f64_at(b, 40)],
            action: u32_at(b, 48),
        })
    }

    /// Encodes the goal.
    pub fn encode(&self) -> [u8; GOAL_LEN] {
        let mut b = [0u8; GOAL_LEN];
        b[..4].copy_from_slice(&CDR_LE);
        put_u32(&mut b, 0, VERSION);
        put_u32(&mut b, 4, self.seq);
        for i in 0..3 {
            put_f64(&mut b, 8 + 8 * i, self.goal[i]);
        }
        put_f64(&mut b, 32, self.tolerance[0]);
        put_f64(&mut b, 40, self.tolerance[1]);
        put_u32(&mut b, 48, self.action);
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let m = Measurement { seq: 7, stamp: 1.5, slider: [0.1, -0.2, 0.3], pusher: [0.4, 0.5, -0.6], flags: 3 };
        assert_eq!(Measurement::decode(&m.encode()), Ok(m));
        let c = Command {
            seq: 9,
            stamp: 2.0,
            sent: 2.001,
            track_time: 0.5,
            velocity: [0.05, -0.01, 0.2],
            compute_time: 3e-4,
            phase: 4,
            limited: 2,
            misses: 1,
            schedule: [0, 1, 2, 255, 0, 0, 0, 0],
        };
        assert_eq!(Command::decode(&c.encode()), Ok(c));
        let g = Goal { seq: 3, goal: [0.1, -0.05, 1.2], tolerance: [0.003, 0.05], action: GOAL_SET };
        let b = g.encode();
        assert_eq!(Goal::decode(&b), Ok(g));
        // The documented offsets (docs/node.md).
        assert_eq!(b[4 + 8..4 + 16], 0.1f64.to_le_bytes());
        assert_eq!(b[4 + 32..4 + 40], 0.003f64.to_le_bytes());
        assert_eq!(b[4 + 48..4 + 52], GOAL_SET.to_le_bytes());
        assert_eq!(Goal::decode(&b[..55]), Err(WireError::Size { got: 55, expected: GOAL_LEN }));
    }

    #[test]
    fn rejects_what_it_cannot_read() {
        let m = Measurement { seq: 0, stamp: 0.0, slider: [0.0; 3], pusher: [0.0; 3], flags: 3 }.encode();
        assert_eq!(Measurement::decode(&m[..71]), Err(WireError::Size { got: 71, expected: 72 }));
        assert_eq!(Measurement::decode(&[]), Err(WireError::Size { got: 0, expected: 72 }));
        let mut big_endian = m;
        big_endian[1] = 0;
        assert_eq!(Measurement::decode(&big_endian), Err(WireError::Header));
        let mut v2 = m;
        v2[4] = 2;
        assert_eq!(Measurement::decode(&v2), Err(WireError::Version(2)));
        // A command is not a measurement.
        let c = Command::decode(&[0u8; COMMAND_LEN]);
        assert_eq!(c, Err(WireError::Header));
    }
}

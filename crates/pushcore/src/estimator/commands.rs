//! The ring of the commands sent, in time order: what the prediction integrates over.

use super::*;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Command {
    pub(super) t: f64,
    pub(super) v: Vector3<f64>,
    pub(super) contact: bool,
}

pub(super) const IDLE: Command = Command { t: f64::NEG_INFINITY, v: Vector3::new(0.0, 0.0, 0.0), contact: true };

/// Fixed-capacity ring of commands in time order.
#[derive(Debug, Clone, Copy)]
pub(super) struct Ring {
    pub(super) buf: [Command; COMMAND_CAPACITY],
    pub(super) start: usize,
    pub(super) len: usize,
    /// An entry was ever overwritten.
    pub(super) lost: bool,
}

impl Ring {
    pub(super) fn new() -> Self {
        Self { buf: [IDLE; COMMAND_CAPACITY], start: 0, len: 0, lost: false }
    }
    pub(super) fn get(&self, i: usize) -> &Command {
        &self.buf[(self.start + i) % COMMAND_CAPACITY]
    }
    pub(super) fn last(&self) -> Option<&Command> {
        (self.len > 0).then(|| self.get(self.len - 1))
    }
    pub(super) fn push(&mut self, c: Command) -> bool {
        if self.len == COMMAND_CAPACITY {
            self.buf[self.start] = c;
            self.start = (self.start + 1) % COMMAND_CAPACITY;
            self.lost = true;
            true
        } else {
            self.buf[(self.start + self.len) % COMMAND_CAPACITY] = c;
            self.len += 1;
            false
        }
    }
    /// Whether the command in effect at `tau` is known.
    pub(super) fn complete_from(&self, tau: f64) -> bool {
        !self.lost || (self.len > 0 && self.get(0).t <= tau + TIME_EPS)
    }
    /// The command in effect at `tau` (the idle command before the first) and the time of
    /// the next one (`+∞` if none).
    pub(super) fn at(&self, tau: f64) -> (Command, f64) {
        let mut cur = IDLE;
        for i in 0..self.len {
            let c = *self.get(i);
            if c.t <= tau + TIME_EPS {
                cur = c;
            } else {
                return (cur, c.t);
            }
        }
        (cur, f64::INFINITY)
    }
    /// Drops the entries before the one in effect at `tau`.
    pub(super) fn prune(&mut self, tau: f64) {
        while self.len >= 2 && self.get(1).t <= tau + TIME_EPS {
            self.start = (self.start + 1) % COMMAND_CAPACITY;
            self.len -= 1;
        }
    }
}

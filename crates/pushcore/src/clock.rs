//! Time handed in, not read: the [`Clock`] a budgeted computation is given by its caller.
//!
//! Controllers take `t` and never read a clock for control. The one computation below the
//! controller layer that must know how long it has been running is the budgeted exact
//! search ([`crate::hybrid`]): it stops when its compute budget runs out, tells each QP its
//! deadline, and reports how long it took. It reads time only from the [`Clock`] its caller
//! hands it. [`Monotonic`] is the machine's monotonic clock (never the wall clock), which the
//! controller layer ([`crate::controller::Controller`]), the bindings and the examples hand
//! in; a test may hand in a clock of its own.
//!
//! The module sits at the bottom of the crate and uses nothing of it, so any layer can be
//! handed a clock without depending on the layer that reads the time.

use std::time::{Duration, Instant};

/// A point in time on a [`Clock`]: opaque, ordered, and moved only by a number of seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Stamp(Instant);

impl Stamp {
    /// The point `seconds` after this one (`seconds >= 0`, finite; a budget).
    ///
    /// # Panics
    /// When `seconds` is negative, not finite or overflows the clock (budgets are validated
    /// before they get here).
    pub fn after(self, seconds: f64) -> Stamp {
        Stamp(self.0 + Duration::from_secs_f64(seconds))
    }

    /// Seconds from `earlier` to this point (`0` if `earlier` is later).
    pub fn seconds_since(self, earlier: Stamp) -> f64 {
        self.0.saturating_duration_since(earlier.0).as_secs_f64()
    }

    /// The monotonic instant of this point, for a solver's own deadline check.
    pub fn instant(self) -> Instant {
        self.0
    }
}

impl From<Instant> for Stamp {
    fn from(i: Instant) -> Self {
        Stamp(i)
    }
}

/// A time source: what a budgeted computation reads instead of the machine's clock.
pub trait Clock {
    /// The current time.
    fn now(&self) -> Stamp;
}

/// The machine's monotonic clock ([`Instant::now`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Monotonic;

impl Clock for Monotonic {
    fn now(&self) -> Stamp {
        Stamp(Instant::now())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_move_by_seconds_and_measure_them() {
        let a = Monotonic.now();
        let b = a.after(0.25);
        assert!(b > a);
        assert!((b.seconds_since(a) - 0.25).abs() < 1e-9);
        assert_eq!(a.seconds_since(b), 0.0);
        assert_eq!(Stamp::from(a.instant()), a);
    }
}

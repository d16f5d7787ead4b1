//! The node's clock: `CLOCK_MONOTONIC` (the clock Python's `time.monotonic()` reads, so
//! stamps from another process on the host compare) or `CLOCK_REALTIME` for hosts whose
//! clocks are synchronised; absolute sleeps, and a short spin to the deadline.

/// Which clock stamps and paces the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockKind {
    /// `CLOCK_MONOTONIC`: one host.
    Monotonic,
    /// `CLOCK_REALTIME`: several hosts with synchronised clocks.
    Realtime,
}

impl ClockKind {
    fn id(self) -> libc::clockid_t {
        match self {
            ClockKind::Monotonic => libc::CLOCK_MONOTONIC,
            ClockKind::Realtime => libc::CLOCK_REALTIME,
        }
    }

    /// Now [s].
    pub fn now(self) -> f64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `ts` is a valid, writable timespec; the clock ids are supported on Linux.
        unsafe { libc::clock_gettime(self.id(), &mut ts) };
        ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
    }

    /// Sleeps until `spin` seconds before `deadline` (an absolute sleep: no drift), then
    /// spins to it. Returns the time it woke.
    pub fn wait_until(self, deadline: f64, spin: f64) -> f64 {
        let wake = deadline - spin;
        if wake > self.now() {
            let ts =
                libc::timespec { tv_sec: wake.floor() as libc::time_t, tv_nsec: (wake.fract() * 1e9) as libc::c_long };
            // SAFETY: a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
            unsafe { libc::clock_nanosleep(self.id(), libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        }
        loop {
            let now = self.now();
            if now >= deadline {
                return now;
            }
            std::hint::spin_loop();
        }
    }
}

/// Asks the kernel for timer wake-ups within 1 µs (the default slack is 50 µs), and, when
/// `realtime` is set, for `SCHED_FIFO` priority `priority` on the calling thread. Returns what
/// was refused (not fatal: the loop runs, its jitter tells).
pub fn tune_thread(realtime: bool, priority: i32) -> Vec<String> {
    let mut refused = Vec::new();
    // SAFETY: prctl with PR_SET_TIMERSLACK takes an integer argument.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong, 0, 0, 0) } != 0 {
        refused.push("timer slack".to_string());
    }
    if realtime {
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: a valid sched_param for the calling thread (pid 0).
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            refused.push(format!("SCHED_FIFO {priority}: {}", std::io::Error::last_os_error()));
        }
    }
    refused
}

//! Allocation-free statistics for the control loop: a fixed-bin histogram gives
//! percentiles of jitter, latency and compute time over a run of any length.

/// A histogram of durations in fixed bins of `bin` seconds up to `bins * bin`; larger
/// values go to the last bin and count in the maximum.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Vec<u64>,
    bin: f64,
    n: u64,
    sum: f64,
    max: f64,
}

impl Histogram {
    /// `bins` bins of `bin` seconds (allocated here, never in `add`).
    pub fn new(bin: f64, bins: usize) -> Self {
        Self { counts: vec![0; bins.max(1)], bin, n: 0, sum: 0.0, max: f64::NEG_INFINITY }
    }

    /// Adds a value (non-finite values are not counted).
    pub fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        let k = ((v.max(0.0) / self.bin) as usize).min(self.counts.len() - 1);
        self.counts[k] += 1;
        self.n += 1;
        self.sum += v;
        self.max = self.max.max(v);
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// The `q` quantile (upper edge of its bin; the maximum for the last bin), NaN when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let target = (q.clamp(0.0, 1.0) * self.n as f64).ceil().max(1.0) as u64;
        let mut acc = 0;
        for (k, &c) in self.counts.iter().enumerate() {
            acc += c;
            if acc >= target {
                return if k + 1 == self.counts.len() { self.max } else { ((k + 1) as f64 * self.bin).min(self.max) };
            }
        }
        self.max
    }

    /// Mean, NaN when empty.
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.sum / self.n as f64
        }
    }

    /// Maximum, NaN when empty.
    pub fn max(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.max
        }
    }

    /// `{"n", "mean", "p50", "p99", "max"}` in milliseconds.
    pub fn summary_ms(&self) -> serde_json::Value {
        let ms = |v: f64| if v.is_finite() { serde_json::json!(1e3 * v) } else { serde_json::Value::Null };
        serde_json::json!({
            "n": self.n,
            "mean": ms(self.mean()),
            "p50": ms(self.quantile(0.5)),
            "p99": ms(self.quantile(0.99)),
            "max": ms(self.max()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::Histogram;

    #[test]
    fn quantiles_within_a_bin() {
        let mut h = Histogram::new(1e-5, 10_000);
        for k in 0..1000 {
            h.add(1e-5 * k as f64);
        }
        assert_eq!(h.count(), 1000);
        assert!((h.quantile(0.5) - 5e-3).abs() <= 2e-5, "{}", h.quantile(0.5));
        assert!((h.quantile(0.99) - 9.9e-3).abs() <= 2e-5);
        assert_eq!(h.max(), 9.99e-3);
        h.add(1.0);
        assert_eq!(h.quantile(1.0), 1.0);
        h.add(f64::NAN);
        assert_eq!(h.count(), 1001);
        assert!(Histogram::new(1e-3, 10).quantile(0.5).is_nan());
    }
}

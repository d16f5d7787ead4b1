//! Mode schedules: one contact mode per horizon segment (model §5-6).

use crate::error::InputError;
use crate::model::Mode;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

/// Number of horizon segments `M` (model §5).
pub const N_SEGMENTS: usize = 8;

/// Number of schedules without relaxed segments, `3^M = 6561`.
pub const N_SCHEDULES: usize = 6561;

/// One mode per horizon segment. A segment may also be *relaxed* (`None`): only the
/// mode-independent constraints `f_nc >= 0`, `|f_tc| <= mu_p f_nc` hold there and `ṗ` is
/// free, a superset of all three modes, which the exact schedule search uses for bounds.
///
/// Text form: 8 characters, `'0'` stick, `'1'` slide left, `'2'` slide right, `'*'`
/// relaxed, first segment first (`"00120000"`). The derived order is lexicographic in
/// that text with sticking first and relaxed segments before all modes, so for schedules
/// without relaxed segments it is the label order of model §6.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Schedule([Option<Mode>; N_SEGMENTS]);

impl Schedule {
    /// Sticking in every segment.
    pub const STICK: Schedule = Schedule([Some(Mode::Stick); N_SEGMENTS]);
    /// Relaxed in every segment.
    pub const RELAXED: Schedule = Schedule([None; N_SEGMENTS]);

    /// From per-segment modes (`None` = relaxed).
    pub const fn new(modes: [Option<Mode>; N_SEGMENTS]) -> Self {
        Schedule(modes)
    }

    /// From per-segment modes, none relaxed.
    pub fn from_modes(modes: [Mode; N_SEGMENTS]) -> Self {
        Schedule(modes.map(Some))
    }

    /// From labels `0`, `1`, `2` (model §3 mode indices).
    pub fn from_labels(labels: [u8; N_SEGMENTS]) -> Result<Self, InputError> {
        let mut out = [None; N_SEGMENTS];
        for (o, &l) in out.iter_mut().zip(&labels) {
            *o =
                Some(Mode::from_index(l).ok_or(InputError::Invalid(
                    "schedule labels must be 0 (stick), 1 (slide left) or 2 (slide right)",
                ))?);
        }
        Ok(Schedule(out))
    }

    /// From a slice of labels, which must have length [`N_SEGMENTS`].
    pub fn from_label_slice(labels: &[u8]) -> Result<Self, InputError> {
        let arr: [u8; N_SEGMENTS] = labels.try_into().map_err(|_| InputError::Length {
            what: "schedule",
            expected: N_SEGMENTS,
            got: labels.len(),
        })?;
        Self::from_labels(arr)
    }

    /// The labels, or `None` if a segment is relaxed.
    pub fn labels(&self) -> Option<[u8; N_SEGMENTS]> {
        let mut out = [0u8; N_SEGMENTS];
        for (o, m) in out.iter_mut().zip(&self.0) {
            *o = (*m)? as u8;
        }
        Some(out)
    }

    /// The `k`-th of the [`N_SCHEDULES`] schedules without relaxed segments, in label order:
    /// the labels are the base-3 digits of `k`, first segment most significant.
    pub fn from_index(k: usize) -> Option<Self> {
        if k >= N_SCHEDULES {
            return None;
        }
        let mut out = [Some(Mode::Stick); N_SEGMENTS];
        let mut r = k;
        for o in out.iter_mut().rev() {
            *o = Mode::from_index((r % 3) as u8);
            r /= 3;
        }
        Some(Schedule(out))
    }

    /// Inverse of [`Schedule::from_index`]; `None` if a segment is relaxed.
    pub fn index(&self) -> Option<usize> {
        self.0.iter().try_fold(0usize, |acc, m| Some(3 * acc + (*m)? as usize))
    }

    /// Per-segment modes (`None` = relaxed).
    pub fn modes(&self) -> &[Option<Mode>; N_SEGMENTS] {
        &self.0
    }

    /// The mode of segment `k` (`None` = relaxed).
    ///
    /// # Panics
    /// If `k >= N_SEGMENTS`.
    pub fn segment(&self, k: usize) -> Option<Mode> {
        self.0[k]
    }

    /// A copy with segment `k` set to `mode`.
    ///
    /// # Panics
    /// If `k >= N_SEGMENTS`.
    pub fn with_segment(mut self, k: usize, mode: Option<Mode>) -> Self {
        self.0[k] = mode;
        self
    }

    /// Whether any segment is relaxed.
    pub fn has_relaxed(&self) -> bool {
        self.0.iter().any(Option::is_none)
    }

    /// Left and right sliding swapped (model §7 symmetry).
    pub fn mirrored(&self) -> Self {
        Schedule(self.0.map(|m| m.map(Mode::mirrored)))
    }

    /// Mode cost `Σ_m W_m [m_m ≠ stick]` (model §6). Relaxed segments cost 0, which keeps
    /// the cost of a partly relaxed schedule a lower bound over its completions.
    pub fn mode_cost(&self, weights: &[f64; N_SEGMENTS]) -> f64 {
        self.0
            .iter()
            .zip(weights)
            .filter(|(m, _)| matches!(m, Some(Mode::SlideLeft | Mode::SlideRight)))
            .map(|(_, w)| w)
            .sum()
    }

    /// Parses the text form (see the type's docs).
    pub fn parse(s: &str) -> Result<Self, InputError> {
        const MSG: &str = "a schedule has 8 characters from '0' (stick), '1' (left), '2' (right), '*' (relaxed)";
        let bytes = s.as_bytes();
        if bytes.len() != N_SEGMENTS {
            return Err(InputError::Invalid(MSG));
        }
        let mut out = [None; N_SEGMENTS];
        for (o, &c) in out.iter_mut().zip(bytes) {
            *o = match c {
                b'0' => Some(Mode::Stick),
                b'1' => Some(Mode::SlideLeft),
                b'2' => Some(Mode::SlideRight),
                b'*' => None,
                _ => return Err(InputError::Invalid(MSG)),
            };
        }
        Ok(Schedule(out))
    }

    /// The text form as a fixed byte array (no allocation).
    pub fn to_bytes(&self) -> [u8; N_SEGMENTS] {
        self.0.map(|m| match m {
            Some(m) => b'0' + m as u8,
            None => b'*',
        })
    }
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule::STICK
    }
}

impl fmt::Display for Schedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for c in self.to_bytes() {
            write!(f, "{}", c as char)?;
        }
        Ok(())
    }
}

impl FromStr for Schedule {
    type Err = InputError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Schedule::parse(s)
    }
}

impl From<[Mode; N_SEGMENTS]> for Schedule {
    fn from(m: [Mode; N_SEGMENTS]) -> Self {
        Schedule::from_modes(m)
    }
}

impl Serialize for Schedule {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Schedule {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Schedule::parse(&s).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_round_trip() {
        for s in ["00120000", "********", "1*2*0*1*", "22222222"] {
            assert_eq!(Schedule::parse(s).unwrap().to_string(), s);
        }
        for s in ["0012000", "001200000", "0012000x", ""] {
            assert!(Schedule::parse(s).is_err());
        }
        assert!(Schedule::from_labels([0, 0, 3, 0, 0, 0, 0, 0]).is_err());
        assert!(Schedule::from_label_slice(&[0, 1]).is_err());
    }

    #[test]
    fn index_matches_label_order() {
        let mut prev = None;
        for k in 0..N_SCHEDULES {
            let s = Schedule::from_index(k).unwrap();
            assert_eq!(s.index(), Some(k));
            assert_eq!(Schedule::from_labels(s.labels().unwrap()).unwrap(), s);
            if let Some(p) = prev {
                assert!(p < s);
            }
            prev = Some(s);
        }
        assert_eq!(Schedule::from_index(0), Some(Schedule::STICK));
        assert!(Schedule::from_index(N_SCHEDULES).is_none());
    }

    #[test]
    fn mode_cost_and_mirror() {
        let w = [0.0, 0.3, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0];
        let s = Schedule::parse("11200*12").unwrap();
        assert!((s.mode_cost(&w) - 0.4).abs() < 1e-15);
        assert_eq!(s.mirrored().to_string(), "22100*21");
        assert_eq!(s.mirrored().mirrored(), s);
    }
}

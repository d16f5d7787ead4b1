//! Exact best-first branch and bound over contact-mode schedules (SPEC §6).
//!
//! The optimum is defined solver-independently as
//! `J* = min_{m ∈ {0,1,2}^M} QP(m) + Σ_k W_k [m_k ≠ 0]` (infeasible schedules count `+∞`);
//! every schedule within `tol(J*) = 1e-6 |J*| + 1e-9` of `J*` is optimal and the label is the
//! lexicographically smallest of them.
//!
//! Nodes fix a prefix `m_1..m_k` of the schedule; the other segments are *relaxed* to the
//! mode-independent constraints (friction cone, `ṗ` free), whose feasible set contains those
//! of all three modes, so `QP(prefix, relaxed) + Σ_{j<=k} W_j [m_j ≠ 0]` is a lower bound on
//! every completion (mode costs are non-negative). Children are evaluated lazily: they enter
//! the queue with their parent's bound plus their own mode cost and are solved only when
//! popped and not yet pruned. A node is pruned when its bound exceeds the incumbent by more
//! than the tie tolerance plus a solver margin, so no schedule that could tie with the optimum
//! is ever discarded and the tie rule is honoured exactly.

use crate::model::Mode;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Most segments a schedule can have.
pub const MAX_SEGMENTS: usize = 16;

/// The outcome of one QP for a (partial) schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QpValue {
    /// Solved; the QP optimum without mode cost.
    Optimal(f64),
    /// Primal infeasible: so is every schedule below this node.
    Infeasible,
    /// The solver failed (numerical trouble, iteration limit).
    Failed,
}

/// Search settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSettings {
    /// Relative tie tolerance (SPEC §6: `1e-6`).
    pub tie_rel: f64,
    /// Absolute tie tolerance (SPEC §6: `1e-9`).
    pub tie_abs: f64,
    /// Extra relative margin before pruning, covering the QP solver's accuracy.
    pub prune_margin_rel: f64,
    /// Node (QP) limit; the result is not certified if it is reached.
    pub max_nodes: usize,
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self { tie_rel: 1e-6, tie_abs: 1e-9, prune_margin_rel: 2e-7, max_nodes: 20_000 }
    }
}

impl SearchSettings {
    fn tie(&self, v: f64) -> f64 {
        self.tie_rel * v.abs() + self.tie_abs
    }
}

/// Result of an exact search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchResult {
    /// The label (the lexicographically smallest optimal schedule); valid when `feasible`.
    pub schedule: [Mode; MAX_SEGMENTS],
    /// Number of segments.
    pub segments: usize,
    /// Its objective (QP optimum + mode cost).
    pub objective: f64,
    /// Lower bound on the optimum proven by the search (equals `objective` within the
    /// tolerance when `certified`).
    pub lower_bound: f64,
    /// Whether the search completed (no node limit hit, no solver failure left unresolved).
    pub certified: bool,
    /// Whether any schedule is feasible.
    pub feasible: bool,
    /// QPs solved.
    pub nodes: usize,
    /// Nodes whose QP failed (treated as not prunable: their subtree was expanded).
    pub failures: usize,
    /// Best schedule strictly worse than the optimum by more than the tie tolerance, if the
    /// search saw one (`f64::INFINITY` otherwise); tests use it to know whether a label is
    /// well-defined against an independent solver.
    pub runner_up: f64,
}

impl SearchResult {
    /// The label as a slice.
    pub fn label(&self) -> &[Mode] {
        &self.schedule[..self.segments]
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bound: f64,
    depth: usize,
    prefix: [Mode; MAX_SEGMENTS],
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
    // BinaryHeap is a max-heap: the "greatest" node is the one with the smallest bound,
    // then the deepest (reaches leaves sooner), then the lexicographically smallest prefix.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .bound
            .total_cmp(&self.bound)
            .then(self.depth.cmp(&other.depth))
            .then_with(|| other.prefix[..other.depth].cmp(&self.prefix[..self.depth]))
    }
}

/// Reusable search state (the node queue is allocated once).
#[derive(Debug)]
pub struct Search {
    settings: SearchSettings,
    heap: BinaryHeap<Node>,
    ties: Vec<(f64, [Mode; MAX_SEGMENTS])>,
    partial: [Option<Mode>; MAX_SEGMENTS],
}

struct Incumbent<'a> {
    best: f64,
    /// Every complete schedule seen within the tie tolerance of `best` (re-filtered as
    /// `best` improves, so a chain of small improvements cannot keep a stale tie).
    ties: &'a mut Vec<(f64, [Mode; MAX_SEGMENTS])>,
    runner_up: f64,
}

impl Incumbent<'_> {
    fn offer(&mut self, s: &SearchSettings, sched: &[Mode; MAX_SEGMENTS], j: f64) {
        if j < self.best {
            self.best = j;
            let limit = j + s.tie(j);
            let mut runner_up = self.runner_up;
            self.ties.retain(|(v, _)| {
                let keep = *v <= limit;
                if !keep {
                    runner_up = runner_up.min(*v);
                }
                keep
            });
            self.runner_up = runner_up;
        }
        if j <= self.best + s.tie(self.best) {
            self.ties.push((j, *sched));
        } else {
            self.runner_up = self.runner_up.min(j);
        }
    }

    fn label(&self, m: usize) -> Option<[Mode; MAX_SEGMENTS]> {
        self.ties.iter().map(|(_, sc)| sc).min_by(|a, b| a[..m].cmp(&b[..m])).copied()
    }
}

impl Search {
    /// A search with the given settings.
    pub fn new(settings: SearchSettings) -> Self {
        Self {
            settings,
            heap: BinaryHeap::with_capacity(4096),
            ties: Vec::with_capacity(256),
            partial: [None; MAX_SEGMENTS],
        }
    }

    /// The settings.
    pub fn settings(&self) -> &SearchSettings {
        &self.settings
    }

    /// Finds the exact optimum over all `3^M` schedules, `M = mode_cost.len()`.
    ///
    /// `qp(schedule)` returns the QP optimum (without mode cost) for a schedule in which
    /// `None` marks a relaxed segment. `warm` are complete schedules tried first as
    /// incumbents (e.g. the family of modes, the previous step's shifted label).
    pub fn solve<F>(&mut self, mode_cost: &[f64], warm: &[&[Mode]], mut qp: F) -> SearchResult
    where
        F: FnMut(&[Option<Mode>]) -> QpValue,
    {
        let m = mode_cost.len().min(MAX_SEGMENTS);
        let s = self.settings;
        let cost_of = |sched: &[Mode]| -> f64 {
            sched.iter().zip(mode_cost).map(|(md, w)| if *md == Mode::Stick { 0.0 } else { *w }).sum()
        };
        self.ties.clear();
        let mut inc = Incumbent { best: f64::INFINITY, ties: &mut self.ties, runner_up: f64::INFINITY };
        let mut nodes = 0usize;
        let mut failures = 0usize;
        let mut unresolved = false;

        for w in warm.iter().filter(|w| w.len() == m) {
            for (p, md) in self.partial.iter_mut().zip(w.iter()) {
                *p = Some(*md);
            }
            nodes += 1;
            if let QpValue::Optimal(v) = qp(&self.partial[..m]) {
                let mut full = [Mode::Stick; MAX_SEGMENTS];
                full[..m].copy_from_slice(w);
                inc.offer(&s, &full, v + cost_of(w));
            }
        }

        self.heap.clear();
        self.heap.push(Node { bound: f64::NEG_INFINITY, depth: 0, prefix: [Mode::Stick; MAX_SEGMENTS] });
        let mut lower_bound = f64::INFINITY;
        while let Some(node) = self.heap.pop() {
            let margin = s.tie(inc.best) + s.prune_margin_rel * inc.best.abs();
            if node.bound > inc.best + margin {
                lower_bound = lower_bound.min(node.bound);
                continue;
            }
            if nodes >= s.max_nodes {
                unresolved = true;
                lower_bound = lower_bound.min(node.bound);
                self.heap.push(node);
                break;
            }
            for k in 0..m {
                self.partial[k] = if k < node.depth { Some(node.prefix[k]) } else { None };
            }
            nodes += 1;
            let fixed_cost = cost_of(&node.prefix[..node.depth]);
            let bound = match qp(&self.partial[..m]) {
                QpValue::Optimal(v) => (v + fixed_cost).max(node.bound),
                QpValue::Infeasible => continue,
                QpValue::Failed => {
                    // No valid bound: keep the parent's and expand, so nothing is lost.
                    failures += 1;
                    if node.depth == m {
                        unresolved = true;
                        continue;
                    }
                    node.bound
                }
            };
            if node.depth == m {
                inc.offer(&s, &node.prefix, bound);
                continue;
            }
            let margin = s.tie(inc.best) + s.prune_margin_rel * inc.best.abs();
            if bound > inc.best + margin {
                lower_bound = lower_bound.min(bound);
                continue;
            }
            for md in Mode::ALL {
                let mut child = node;
                child.prefix[node.depth] = md;
                child.depth = node.depth + 1;
                child.bound = bound + if md == Mode::Stick { 0.0 } else { mode_cost[node.depth] };
                self.heap.push(child);
            }
        }
        for n in self.heap.drain() {
            lower_bound = lower_bound.min(n.bound);
        }
        let label = inc.label(m);
        let (best, runner_up) = (inc.best, inc.runner_up);
        let feasible = label.is_some();
        let certified = !unresolved;
        SearchResult {
            schedule: label.unwrap_or([Mode::Stick; MAX_SEGMENTS]),
            segments: m,
            objective: best,
            lower_bound: best.min(lower_bound),
            certified,
            feasible,
            nodes,
            failures,
            runner_up,
        }
    }
}

/// Brute-force enumeration of all `3^M` schedules with the same tie rule: the reference
/// the search is tested against. Returns `(label, objective, runner_up)`, `None` if no
/// schedule is feasible.
pub fn enumerate<F>(mode_cost: &[f64], settings: &SearchSettings, mut qp: F) -> Option<(Vec<Mode>, f64, f64)>
where
    F: FnMut(&[Option<Mode>]) -> QpValue,
{
    let m = mode_cost.len();
    let total = 3usize.pow(m as u32);
    let mut values = Vec::with_capacity(total);
    let mut sched = vec![Some(Mode::Stick); m];
    for code in 0..total {
        // Lexicographic order: segment 0 is the most significant digit.
        let mut c = code;
        for k in (0..m).rev() {
            sched[k] = Mode::from_index((c % 3) as u8);
            c /= 3;
        }
        let j = match qp(&sched) {
            QpValue::Optimal(v) => {
                v + sched
                    .iter()
                    .zip(mode_cost)
                    .map(|(md, w)| if *md == Some(Mode::Stick) { 0.0 } else { *w })
                    .sum::<f64>()
            }
            _ => f64::INFINITY,
        };
        values.push((j, sched.iter().map(|x| x.unwrap_or(Mode::Stick)).collect::<Vec<_>>()));
    }
    let best = values.iter().map(|v| v.0).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return None;
    }
    let tol = settings.tie(best);
    let label = values.iter().find(|v| v.0 <= best + tol).map(|v| v.1.clone())?;
    let runner_up = values.iter().map(|v| v.0).filter(|j| *j > best + tol).fold(f64::INFINITY, f64::min);
    Some((label, best, runner_up))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A synthetic convex-like oracle: relaxed segments take the minimum over their modes of
    /// a per-segment cost, plus a coupling term; always a valid lower bound.
    fn synthetic(costs: &[[f64; 3]], infeasible: Option<(usize, Mode)>) -> impl FnMut(&[Option<Mode>]) -> QpValue + '_ {
        move |s: &[Option<Mode>]| {
            let mut v = 0.0;
            for (k, m) in s.iter().enumerate() {
                match m {
                    Some(md) => {
                        if infeasible == Some((k, *md)) {
                            return QpValue::Infeasible;
                        }
                        v += costs[k][*md as usize];
                    }
                    None => v += costs[k].iter().copied().fold(f64::INFINITY, f64::min),
                }
            }
            QpValue::Optimal(v)
        }
    }

    proptest! {
        #[test]
        fn search_matches_enumeration(
            raw in prop::collection::vec(prop::array::uniform3(0u8..4), 8),
            w in prop::collection::vec(0u8..3, 8),
        ) {
            // Small integer costs make ties frequent, which exercises the tie rule.
            let costs: Vec<[f64; 3]> = raw.iter().map(|r| [r[0] as f64, r[1] as f64, r[2] as f64]).collect();
            let mode_cost: Vec<f64> = w.iter().map(|x| *x as f64 * 0.5).collect();
            let settings = SearchSettings::default();
            let mut search = Search::new(settings);
            let res = search.solve(&mode_cost, &[], synthetic(&costs, None));
            let (label, best, _) = enumerate(&mode_cost, &settings, synthetic(&costs, None)).unwrap();
            prop_assert!(res.certified && res.feasible);
            prop_assert!((res.objective - best).abs() <= 1e-9);
            prop_assert_eq!(res.label(), &label[..]);
        }
    }

    #[test]
    fn infeasible_branches_are_skipped_and_warm_starts_count() {
        let costs = vec![[1.0, 0.0, 2.0]; 8];
        let mode_cost = vec![0.0, 0.3, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0];
        let mut search = Search::new(SearchSettings::default());
        let warm = [Mode::Stick; 8];
        let res = search.solve(&mode_cost, &[&warm], synthetic(&costs, Some((0, Mode::SlideLeft))));
        let (label, best, _) =
            enumerate(&mode_cost, &SearchSettings::default(), synthetic(&costs, Some((0, Mode::SlideLeft)))).unwrap();
        assert_eq!(res.label(), &label[..]);
        assert!((res.objective - best).abs() < 1e-12);
        assert_ne!(res.label()[0], Mode::SlideLeft);
    }

    #[test]
    fn nothing_feasible_is_reported() {
        let mut search = Search::new(SearchSettings::default());
        let res = search.solve(&[0.0; 8], &[], |_| QpValue::Infeasible);
        assert!(!res.feasible);
        assert!(res.objective.is_infinite());
    }
}

//! Exact best-first branch and bound over contact-mode schedules (model §6).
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
//!
//! Four refinements cut the number of QPs without weakening any of this:
//!
//! * **Inherited bounds** ([`SearchSettings::inherit`]). When a node's relaxed optimum already
//!   satisfies mode `m` on the next segment ([`Oracle::satisfied`]), the child fixing `m` is
//!   not solved: it keeps its parent's bound (valid, since its feasible set is a subset) and
//!   the parent's solution, and is expanded directly. The search thus dives to the leaf that
//!   the relaxation points at in one QP per leaf. Only the *bound* is inherited; every leaf's
//!   value is always its own QP.
//! * **Tie pruning** ([`SearchSettings::lex_prune`]). Popped bounds never decrease (children
//!   never have a smaller bound than their parent), so once a node with bound `>= J_best` is
//!   popped the incumbent value is final and all that is left is finding the lexicographically
//!   smallest tie. A subtree whose prefix sorts after the current smallest tie `L` holds only
//!   schedules that sort after `L` and cost at least `J_best`, so it can neither change the
//!   optimum nor the label and is skipped. ("At least `J_best`" is read to the QPs' accuracy,
//!   [`SearchSettings::accuracy_rel`]: a dual bound that is tight at the incumbent falls
//!   short of the leaf's primal value by the duality gap.)
//! * **Cutoffs** ([`SearchSettings::cutoff`]). Every QP is told the value above which it no
//!   longer matters (the prune threshold); an oracle may stop as soon as it *proves* its value
//!   exceeds it (e.g. by a dual bound, weak duality) and return [`QpValue::Above`].
//!
//! * **Prior bounds** ([`SearchSettings::prior`]). Weak duality holds for *any* dual vector,
//!   so a node's dual solution from the previous control step, evaluated on the new data,
//!   is a proven bound that often prunes the node again without a QP.
//!
//! A compute budget ([`SearchSettings::budget`], on the [`Clock`] the caller hands the search)
//! turns the search into an anytime algorithm:
//! when it runs out, the result is the best schedule found so far, not certified, with a
//! lower bound (the smallest bound of any unexplored subtree) that bounds the optimality gap.
//! The budget starts to apply once a warm schedule has a value, and not before the warm
//! starts the caller exempts ([`Search::solve_on`]; `HybridMpc` exempts the previous label
//! shifted and the classifier's guess), so a budgeted search with a warm start is never
//! without a schedule. A later warm start whose prior bound already lies above the incumbent
//! is not solved. Measured before this rule, on 2 loaded cores: the real-time search at
//! 250 Hz ran out of its 2.4 ms before its first QP on most steps, applied sticking-only, and
//! lost the track (144 mm).

use crate::clock::{Clock, Monotonic, Stamp};
use crate::error::SettingsError;
use crate::model::Mode;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Most segments a schedule can have.
pub const MAX_SEGMENTS: usize = 16;

/// The outcome of one QP for a (partial) schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QpValue {
    /// Solved; the QP optimum without mode cost (for a schedule with relaxed segments, any
    /// valid lower bound on it that is tight at the optimum, e.g. a dual bound).
    Optimal(f64),
    /// Stopped early: a proven lower bound on the QP optimum (without mode cost) that
    /// exceeds the cutoff the oracle was given.
    Above(f64),
    /// Primal infeasible: so is every schedule below this node.
    Infeasible,
    /// The solver failed (numerical trouble, iteration or time limit).
    Failed,
}

/// What the search asks of one QP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ask {
    /// Values above this (without mode cost) no longer matter: the oracle may stop once it
    /// proves the optimum exceeds it. `+∞` = solve to optimality.
    pub cutoff: f64,
    /// The search's deadline on the clock it was handed, if it has a budget: a QP still
    /// running then may give up ([`QpValue::Failed`]).
    pub deadline: Option<Stamp>,
}

/// Prior knowledge of a node's QP ([`Oracle::prior`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// A proven lower bound on the QP optimum (without mode cost).
    pub bound: f64,
    /// The oracle expects the node to lie well below the optimum (it did at the previous
    /// step), so its QP would only be spent on a bound its children improve on anyway: the
    /// search may expand it on `bound` without solving it. A hint for the work only.
    pub expand: bool,
}

/// The QPs the search runs on: one per (partial) schedule, `None` marking a relaxed segment.
///
/// Any `FnMut(&[Option<Mode>]) -> QpValue` is an oracle that always solves to optimality and
/// reports no satisfied modes.
pub trait Oracle {
    /// Solves the QP of `schedule` (`None` = relaxed segment).
    fn qp(&mut self, schedule: &[Option<Mode>], ask: Ask) -> QpValue;

    /// After [`Oracle::qp`] returned [`QpValue::Optimal`]: the modes whose constraints the
    /// optimum satisfies on (relaxed) segment `k`, as a bit mask (`1 << mode`). A wrong answer
    /// costs QPs, never exactness; `0` (the default) means none.
    fn satisfied(&self, _segment: usize) -> u8 {
        0
    }

    /// What is known of the QP of `schedule` without solving it, e.g. from a dual vector
    /// kept from the previous control step (weak duality holds for any dual vector).
    /// `None` (the default): nothing.
    fn prior(&mut self, _schedule: &[Option<Mode>]) -> Option<Prior> {
        None
    }
}

impl<F: FnMut(&[Option<Mode>]) -> QpValue> Oracle for F {
    fn qp(&mut self, schedule: &[Option<Mode>], _ask: Ask) -> QpValue {
        self(schedule)
    }
}

/// Search settings. `Default` is the exact search used for labels (no budget).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSettings {
    /// Relative tie tolerance (model §6: `1e-6`).
    pub tie_rel: f64,
    /// Absolute tie tolerance (model §6: `1e-9`).
    pub tie_abs: f64,
    /// Extra relative margin before pruning, covering the QP solver's accuracy.
    pub prune_margin_rel: f64,
    /// Node (QP) limit; the result is not certified if it is reached.
    pub max_nodes: usize,
    /// Relative accuracy of QP values and bounds (the solver's gap tolerance, 1e-10, with a
    /// margin). Tie pruning treats a bound this close to the incumbent as not below it: a
    /// relaxation that is tight at the incumbent proves a bound short of the leaf's value
    /// by about the duality gap, and a schedule better by less than this is not resolved by
    /// the QPs anyway.
    pub accuracy_rel: f64,
    /// Compute budget per search [s]; `None` = run to the certificate. When it runs out the
    /// best schedule so far is returned, not certified, with its gap bound.
    pub budget: Option<f64>,
    /// Inherit bounds where the parent's relaxed optimum satisfies the child's mode (module
    /// docs). Exact either way; on by default because it saves QPs.
    pub inherit: bool,
    /// Skip subtrees that can only hold ties sorting after the current label (module docs).
    /// Exact either way; on by default.
    pub lex_prune: bool,
    /// Tell every QP the value above which it no longer matters (module docs). Exact either
    /// way.
    pub cutoff: bool,
    /// Before solving a node, ask [`Oracle::prior`] whether it is already proven above
    /// the prune threshold (`HybridMpc`: the node's dual vector of the previous control
    /// step, evaluated on the new data). Exact either way.
    pub prior: bool,
    /// Bound relaxations by their dual iterate (weak duality) rather than by the primal
    /// objective of an approximately feasible point (used by `HybridMpc`).
    pub dual_bound: bool,
    /// With `dual_bound`: relaxations stop once Clarabel's relative gap and residuals are
    /// below this (`0` = full tolerances); the dual bound is then about this much short of
    /// the relaxation's optimum, never above it. Leaves are always solved in full.
    /// Default `1e-5` (`1e-8` before): on 200 model §7 states per pusher, cold, side by side
    /// in one run on 2 loaded cores, the median search went 13.8 -> 12.7 ms (point) and
    /// 23.5 -> 20.9 ms (line) for about one more QP a search, with the same labels and
    /// objectives (`cargo run --release -p pushcore --example hybrid_bench -- 200 noloop`).
    pub bound_tol: f64,
    /// Which warm incumbents `HybridMpc` tries before the search.
    pub warm: WarmStart,
}

/// Warm incumbents tried before the search, in this order (each one QP, unless a prior bound
/// rules a later one out). They change the work, never the result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WarmStart {
    /// The previous label shifted by the time since it was computed.
    pub previous: bool,
    /// The classifier's prediction, when one is loaded.
    pub classifier: bool,
    /// The family of modes.
    pub family: bool,
}

impl Default for WarmStart {
    fn default() -> Self {
        Self { previous: true, classifier: true, family: false }
    }
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            tie_rel: 1e-6,
            tie_abs: 1e-9,
            prune_margin_rel: 2e-7,
            max_nodes: 20_000,
            accuracy_rel: 1e-9,
            budget: None,
            inherit: true,
            lex_prune: true,
            cutoff: true,
            prior: true,
            dual_bound: true,
            bound_tol: 1e-5,
            warm: WarmStart::default(),
        }
    }
}

impl SearchSettings {
    fn tie(&self, v: f64) -> f64 {
        self.tie_rel * v.abs() + self.tie_abs
    }

    fn accuracy(&self, v: f64) -> f64 {
        self.accuracy_rel * v.abs() + self.tie_abs
    }

    /// The search as it was before the refinements of the module docs (for benchmarks).
    pub fn plain() -> Self {
        Self {
            inherit: false,
            lex_prune: false,
            cutoff: false,
            prior: false,
            dual_bound: false,
            bound_tol: 0.0,
            warm: WarmStart { previous: true, classifier: false, family: true },
            ..Self::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        for (name, v) in [
            ("search.tie_rel", self.tie_rel),
            ("search.tie_abs", self.tie_abs),
            ("search.prune_margin_rel", self.prune_margin_rel),
            ("search.accuracy_rel", self.accuracy_rel),
            ("search.bound_tol", self.bound_tol),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err(SettingsError::Invalid { name, value: v, reason: "must lie in [0, 1)" });
            }
        }
        if self.max_nodes == 0 {
            return Err(SettingsError::Invalid { name: "search.max_nodes", value: 0.0, reason: "must be >= 1" });
        }
        if let Some(b) = self.budget {
            if !(b.is_finite() && b > 0.0 && b <= 3600.0) {
                return Err(SettingsError::Invalid {
                    name: "search.budget",
                    value: b,
                    reason: "must be in (0, 3600] s (or absent for no budget)",
                });
            }
        }
        Ok(())
    }
}

/// Result of an exact search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchResult {
    /// The label (the lexicographically smallest optimal schedule); valid when `feasible`.
    /// Without a certificate: the lexicographically smallest of the best schedules found.
    pub schedule: [Mode; MAX_SEGMENTS],
    /// Number of segments.
    pub segments: usize,
    /// Its objective (QP optimum + mode cost): the best found.
    pub objective: f64,
    /// Lower bound on the optimum proven by the search (equals `objective` within the
    /// tolerance when `certified`).
    pub lower_bound: f64,
    /// Whether the search completed (no node limit or budget hit, no solver failure left
    /// unresolved).
    pub certified: bool,
    /// Whether any schedule was found feasible.
    pub feasible: bool,
    /// Whether the budget ran out.
    pub out_of_time: bool,
    /// QPs solved (warm starts included).
    pub nodes: usize,
    /// Of those, warm-start QPs.
    pub warm_nodes: usize,
    /// Nodes expanded on an inherited bound, without a QP.
    pub inherited: usize,
    /// Nodes pruned by a prior bound ([`Oracle::prior`]), without a QP.
    pub prior_pruned: usize,
    /// Nodes expanded on a prior bound, without a QP.
    pub prior_expanded: usize,
    /// QPs stopped early by their cutoff.
    pub cut_off: usize,
    /// Nodes whose QP failed (treated as not prunable: their subtree was expanded).
    pub failures: usize,
    /// Best schedule strictly worse than the optimum by more than the tie tolerance, if the
    /// search saw one (`f64::INFINITY` otherwise; a lower bound on it where a QP was cut
    /// off); tests use it to know whether a label is well-defined against an independent
    /// solver.
    pub runner_up: f64,
}

impl SearchResult {
    /// The label as a slice.
    pub fn label(&self) -> &[Mode] {
        &self.schedule[..self.segments]
    }

    /// The proven optimality gap `objective - lower_bound` (`0` when certified up to the
    /// tolerance, `+∞` when nothing feasible was found in an uncertified search).
    pub fn gap(&self) -> f64 {
        if self.objective.is_finite() {
            (self.objective - self.lower_bound).max(0.0)
        } else if self.certified {
            0.0
        } else {
            f64::INFINITY
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bound: f64,
    depth: usize,
    prefix: [Mode; MAX_SEGMENTS],
    /// The bound is inherited together with the parent's relaxed optimum, whose satisfied
    /// modes per segment are `satisfied`; the node needs no QP unless it is a leaf.
    inherited: bool,
    satisfied: [u8; MAX_SEGMENTS],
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
            if !self.ties.iter().any(|(_, t)| t == sched) {
                self.ties.push((j, *sched));
            }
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

    /// Replaces the settings.
    ///
    /// # Errors
    /// As [`SearchSettings::validate`].
    pub fn set_settings(&mut self, settings: SearchSettings) -> Result<(), SettingsError> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// Finds the exact optimum over all `3^M` schedules, `M = mode_cost.len()`.
    ///
    /// `oracle` solves the QP of a schedule in which `None` marks a relaxed segment. `warm`
    /// are complete schedules tried first as incumbents (e.g. the previous step's shifted
    /// label, the classifier's prediction); they change how much work the search does,
    /// never its result. A budget runs on the machine's monotonic clock.
    #[deprecated(since = "0.3.0", note = "use `solve_on`, handing the search its clock")]
    pub fn solve<O: Oracle + ?Sized>(&mut self, mode_cost: &[f64], warm: &[&[Mode]], oracle: &mut O) -> SearchResult {
        self.solve_on(mode_cost, warm, 1, oracle, &Monotonic)
    }

    /// As [`Search::solve_on`] on the machine's monotonic clock.
    #[deprecated(since = "0.3.0", note = "use `solve_on`, handing the search its clock")]
    pub fn solve_warm<O: Oracle + ?Sized>(
        &mut self,
        mode_cost: &[f64],
        warm: &[&[Mode]],
        exempt: usize,
        oracle: &mut O,
    ) -> SearchResult {
        self.solve_on(mode_cost, warm, exempt, oracle, &Monotonic)
    }

    /// Finds the exact optimum over all `3^M` schedules, `M = mode_cost.len()`.
    ///
    /// `oracle` solves the QP of a schedule in which `None` marks a relaxed segment. `warm`
    /// are complete schedules tried first as incumbents (e.g. the previous step's shifted
    /// label, the classifier's prediction); they change how much work the search does,
    /// never its result. The first `exempt` of them are solved whatever the budget (unless
    /// a prior bound proves they cannot be the incumbent); the budget applies to the rest
    /// once a warm start has a value.
    ///
    /// `clock` is the only time the search reads: the budget ([`SearchSettings::budget`])
    /// runs from the clock's time at the call, and each QP is told the deadline on it
    /// ([`Ask::deadline`]). Without a budget the clock changes nothing.
    pub fn solve_on<O: Oracle + ?Sized>(
        &mut self,
        mode_cost: &[f64],
        warm: &[&[Mode]],
        exempt: usize,
        oracle: &mut O,
        clock: &dyn Clock,
    ) -> SearchResult {
        let mut run = Run::start(self.settings, mode_cost, clock, &mut self.ties, &mut self.partial);
        run.warm_starts(warm, exempt, oracle);
        self.heap.clear();
        self.heap.push(Node {
            bound: f64::NEG_INFINITY,
            depth: 0,
            prefix: [Mode::Stick; MAX_SEGMENTS],
            inherited: false,
            satisfied: [0; MAX_SEGMENTS],
        });
        run.tree(&mut self.heap, oracle);
        run.result(&mut self.heap)
    }
}

/// The work counters of a search (those of [`SearchResult`]).
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    nodes: usize,
    warm_nodes: usize,
    inherited: usize,
    prior_pruned: usize,
    prior_expanded: usize,
    cut_off: usize,
    failures: usize,
}

/// One search while it runs ([`Search::solve_on`]), in its steps: set-up ([`Run::start`]),
/// the warm incumbents ([`Run::warm_starts`]), the tree ([`Run::tree`]: bounding each
/// popped node, evaluating it by [`Run::evaluate`], offering leaves to the incumbent,
/// expanding the rest by [`expand`]) and the result ([`Run::result`]).
struct Run<'a> {
    s: SearchSettings,
    /// Segments.
    m: usize,
    mode_cost: &'a [f64],
    clock: &'a dyn Clock,
    deadline: Option<Stamp>,
    inc: Incumbent<'a>,
    partial: &'a mut [Option<Mode>; MAX_SEGMENTS],
    /// Warm leaves solved before the tree, reused when the tree reaches them (no second QP).
    warm_values: [([Mode; MAX_SEGMENTS], QpValue); 8],
    n_warm_values: usize,
    /// The smallest bound of any subtree left unexplored.
    lower_bound: f64,
    /// A node or leaf was left without a resolved value (limit, budget, failure).
    unresolved: bool,
    timed_out: bool,
    counts: Counts,
}

impl<'a> Run<'a> {
    /// Set-up: the deadline (the budget from the clock's time now) and an empty incumbent.
    fn start(
        s: SearchSettings,
        mode_cost: &'a [f64],
        clock: &'a dyn Clock,
        ties: &'a mut Vec<(f64, [Mode; MAX_SEGMENTS])>,
        partial: &'a mut [Option<Mode>; MAX_SEGMENTS],
    ) -> Self {
        let start = clock.now();
        ties.clear();
        Run {
            s,
            m: mode_cost.len().min(MAX_SEGMENTS),
            mode_cost,
            clock,
            deadline: s.budget.map(|b| start.after(b)),
            inc: Incumbent { best: f64::INFINITY, ties, runner_up: f64::INFINITY },
            partial,
            warm_values: [([Mode::Stick; MAX_SEGMENTS], QpValue::Failed); 8],
            n_warm_values: 0,
            lower_bound: f64::INFINITY,
            unresolved: false,
            timed_out: false,
            counts: Counts::default(),
        }
    }

    fn out_of_time(&self) -> bool {
        let now = self.clock.now();
        self.deadline.is_some_and(|d| now >= d)
    }

    /// The mode cost of a (partial) schedule.
    fn cost_of(&self, sched: &[Mode]) -> f64 {
        sched.iter().zip(self.mode_cost).map(|(md, w)| if *md == Mode::Stick { 0.0 } else { *w }).sum()
    }

    /// Bounds above this cannot reach the incumbent `best` (tie tolerance plus a margin).
    fn prune_level(&self, best: f64) -> f64 {
        best + self.s.tie(best) + self.s.prune_margin_rel * best.abs()
    }

    /// What the QP of a node with mode cost `fixed_cost` is asked, given the incumbent.
    fn ask(&self, fixed_cost: f64) -> Ask {
        let best = self.inc.best;
        Ask {
            cutoff: if self.s.cutoff { self.prune_level(best) - fixed_cost } else { f64::INFINITY },
            deadline: self.deadline,
        }
    }

    /// A bound that pruned or cut off a node: a leaf's bounds the runner-up, a subtree's the
    /// unexplored part.
    fn set_aside(&mut self, node: &Node, bound: f64) {
        if node.depth == self.m {
            self.inc.runner_up = self.inc.runner_up.min(bound);
        } else {
            self.lower_bound = self.lower_bound.min(bound);
        }
    }

    /// The warm incumbents, solved before the tree (the module docs on the budget).
    fn warm_starts<O: Oracle + ?Sized>(&mut self, warm: &[&[Mode]], exempt: usize, oracle: &mut O) {
        let m = self.m;
        for (i, w) in warm.iter().enumerate().filter(|(_, w)| w.len() == m) {
            if warm[..i].contains(w) {
                continue;
            }
            // Until one warm schedule has a value the budget does not apply: a budgeted search
            // always returns a schedule at least as good as its first warm start (the previous
            // label shifted, the classifier's guess), never none.
            let have = self.inc.best.is_finite();
            let timed = have && i >= exempt;
            if (timed && self.out_of_time()) || self.counts.nodes >= self.s.max_nodes {
                break;
            }
            for (p, md) in self.partial.iter_mut().zip(w.iter()) {
                *p = Some(*md);
            }
            let fixed_cost = self.cost_of(w);
            // A later warm start whose prior bound already lies above the prune level cannot
            // become the incumbent: no QP (the tree prunes its leaf the same way).
            if have && self.s.prior {
                if let Some(p) = oracle.prior(&self.partial[..m]) {
                    if p.bound + fixed_cost > self.prune_level(self.inc.best) {
                        self.counts.prior_pruned += 1;
                        continue;
                    }
                }
            }
            self.counts.nodes += 1;
            self.counts.warm_nodes += 1;
            let mut full = [Mode::Stick; MAX_SEGMENTS];
            full[..m].copy_from_slice(w);
            let mut a = self.ask(fixed_cost);
            if !timed {
                a.deadline = None;
            }
            let value = oracle.qp(&self.partial[..m], a);
            if self.n_warm_values < self.warm_values.len() {
                self.warm_values[self.n_warm_values] = (full, value);
                self.n_warm_values += 1;
            }
            match value {
                QpValue::Optimal(v) => self.inc.offer(&self.s, &full, v + fixed_cost),
                QpValue::Above(v) => self.inc.runner_up = self.inc.runner_up.min(v + fixed_cost),
                _ => {}
            }
        }
    }

    /// Best-first branch and bound from the root in `heap`, until the queue is empty or a
    /// limit (nodes, budget) stops it with the node it would have solved put back.
    fn tree<O: Oracle + ?Sized>(&mut self, heap: &mut BinaryHeap<Node>, oracle: &mut O) {
        let (s, m) = (self.s, self.m);
        while let Some(node) = heap.pop() {
            // Bounding: nodes that cannot reach the incumbent, and (tie pruning) subtrees that
            // sort after the smallest tie once the incumbent value is final.
            if node.bound > self.prune_level(self.inc.best) {
                self.lower_bound = self.lower_bound.min(node.bound);
                continue;
            }
            if s.lex_prune && node.bound >= self.inc.best - s.accuracy(self.inc.best) {
                if let Some(label) = self.inc.label(m) {
                    if node.prefix[..node.depth] > label[..node.depth] {
                        continue;
                    }
                }
            }
            let solve = !node.inherited || node.depth == m;
            if solve && (self.counts.nodes >= s.max_nodes || self.out_of_time()) {
                self.unresolved = true;
                self.timed_out = self.counts.nodes < s.max_nodes;
                heap.push(node);
                break;
            }
            let (bound, satisfied) = if solve {
                match self.evaluate(&node, heap, oracle) {
                    Some(v) => v,
                    None => continue,
                }
            } else {
                self.counts.inherited += 1;
                (node.bound, node.satisfied)
            };
            // Incumbent update at a leaf; expansion of a subtree still below the prune level.
            if node.depth == m {
                self.inc.offer(&s, &node.prefix, bound);
                continue;
            }
            if bound > self.prune_level(self.inc.best) {
                self.lower_bound = self.lower_bound.min(bound);
                continue;
            }
            expand(heap, self.mode_cost, &node, bound, &satisfied);
        }
    }

    /// A node's bound and the modes its relaxed optimum satisfies per segment, from its prior
    /// (which may prune it, or expand it without a QP) or its QP (a warm leaf's value when
    /// known); `None` when the node is done with (pruned, cut off, infeasible, expanded on
    /// its prior, or a failed leaf).
    fn evaluate<O: Oracle + ?Sized>(
        &mut self,
        node: &Node,
        heap: &mut BinaryHeap<Node>,
        oracle: &mut O,
    ) -> Option<(f64, [u8; MAX_SEGMENTS])> {
        let (s, m) = (self.s, self.m);
        let fixed_cost = self.cost_of(&node.prefix[..node.depth]);
        for k in 0..m {
            self.partial[k] = if k < node.depth { Some(node.prefix[k]) } else { None };
        }
        let level = self.prune_level(self.inc.best);
        let prior = if s.prior { oracle.prior(&self.partial[..m]) } else { None };
        let mut skip = None;
        if let Some(p) = prior {
            let b = (p.bound + fixed_cost).max(node.bound);
            if b > level {
                self.counts.prior_pruned += 1;
                self.set_aside(node, b);
                return None;
            }
            if p.expand && node.depth < m {
                skip = Some(b);
            }
        }
        if let Some(b) = skip {
            self.counts.prior_expanded += 1;
            expand(heap, self.mode_cost, node, b, &[0; MAX_SEGMENTS]);
            return None;
        }
        let known = if node.depth == m {
            self.warm_values[..self.n_warm_values].iter().find(|(w, _)| w[..m] == node.prefix[..m]).map(|(_, v)| *v)
        } else {
            None
        };
        // A warm leaf's value was proven for an incumbent at least as large as now, so an
        // `Above` stays valid; a failure is retried.
        let value = match known {
            Some(v @ (QpValue::Optimal(_) | QpValue::Above(_) | QpValue::Infeasible)) => v,
            _ => {
                self.counts.nodes += 1;
                oracle.qp(&self.partial[..m], self.ask(fixed_cost))
            }
        };
        match value {
            QpValue::Optimal(v) => {
                let mut sat = [0u8; MAX_SEGMENTS];
                if s.inherit && node.depth < m {
                    sat[node.depth] = oracle.satisfied(node.depth);
                    // Only the next segment is needed now; deeper ones are read only if the
                    // child inherits this solution.
                    if sat[node.depth] != 0 {
                        for (k, v) in sat.iter_mut().enumerate().take(m).skip(node.depth + 1) {
                            *v = oracle.satisfied(k);
                        }
                    }
                }
                Some(((v + fixed_cost).max(node.bound), sat))
            }
            QpValue::Above(v) => {
                self.counts.cut_off += 1;
                self.set_aside(node, (v + fixed_cost).max(node.bound));
                None
            }
            QpValue::Infeasible => None,
            QpValue::Failed => {
                // No valid bound: keep the parent's and expand, so nothing is lost.
                self.counts.failures += 1;
                if node.depth == m {
                    self.unresolved = true;
                    self.lower_bound = self.lower_bound.min(node.bound);
                    return None;
                }
                Some((node.bound, [0; MAX_SEGMENTS]))
            }
        }
    }

    /// The label (the smallest tie), its objective, the proven lower bound (with whatever
    /// the tree left in `heap`) and the counters.
    fn result(self, heap: &mut BinaryHeap<Node>) -> SearchResult {
        let mut lower_bound = self.lower_bound;
        for n in heap.drain() {
            lower_bound = lower_bound.min(n.bound);
        }
        let label = self.inc.label(self.m);
        let (best, runner_up) = (self.inc.best, self.inc.runner_up);
        let c = self.counts;
        SearchResult {
            schedule: label.unwrap_or([Mode::Stick; MAX_SEGMENTS]),
            segments: self.m,
            objective: best,
            lower_bound: best.min(lower_bound),
            certified: !self.unresolved,
            feasible: label.is_some(),
            out_of_time: self.timed_out,
            nodes: c.nodes,
            warm_nodes: c.warm_nodes,
            inherited: c.inherited,
            prior_pruned: c.prior_pruned,
            prior_expanded: c.prior_expanded,
            cut_off: c.cut_off,
            failures: c.failures,
            runner_up,
        }
    }
}

/// Node expansion: the three children of `node`, each with the parent's `bound` plus its own
/// mode cost, inheriting the bound where the parent's relaxed optimum satisfies its mode.
fn expand(heap: &mut BinaryHeap<Node>, mode_cost: &[f64], node: &Node, bound: f64, satisfied: &[u8; MAX_SEGMENTS]) {
    for md in Mode::ALL {
        let mut child = *node;
        child.prefix[node.depth] = md;
        child.depth = node.depth + 1;
        child.bound = bound + if md == Mode::Stick { 0.0 } else { mode_cost[node.depth] };
        child.inherited = satisfied[node.depth] & (1 << md as u8) != 0;
        child.satisfied = *satisfied;
        heap.push(child);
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

    /// The synthetic oracle with the [`Oracle`] extras: it reports the modes attaining each
    /// relaxed segment's minimum as satisfied (or, `lie`, arbitrary masks), and proves values
    /// above the cutoff with a bound that is `slack` short of the value.
    struct Rich<'a> {
        costs: &'a [[f64; 3]],
        lie: Option<u64>,
        slack: f64,
        last: [u8; MAX_SEGMENTS],
        calls: usize,
    }

    impl Oracle for Rich<'_> {
        fn qp(&mut self, s: &[Option<Mode>], ask: Ask) -> QpValue {
            self.calls += 1;
            let mut v = 0.0;
            for (k, m) in s.iter().enumerate() {
                let c = &self.costs[k];
                let min = c.iter().copied().fold(f64::INFINITY, f64::min);
                self.last[k] = match (m, self.lie) {
                    (Some(_), _) => 0,
                    (None, Some(seed)) => ((seed >> (3 * k + self.calls % 5)) & 7) as u8,
                    (None, None) => (0..3).filter(|&i| c[i] == min).fold(0, |a, i| a | 1 << i),
                };
                v += match m {
                    Some(md) => c[*md as usize],
                    None => min,
                };
            }
            if v - self.slack > ask.cutoff {
                QpValue::Above(v - self.slack)
            } else {
                QpValue::Optimal(v)
            }
        }

        fn satisfied(&self, k: usize) -> u8 {
            self.last[k]
        }
    }

    proptest! {
        #[test]
        fn refinements_keep_the_result_exact(
            raw in prop::collection::vec(prop::array::uniform3(0u8..4), 8),
            w in prop::collection::vec(0u8..3, 8),
            lie in prop::option::of(any::<u64>()),
            warm in prop::collection::vec(0u8..3, 8),
            flags in 0u8..8,
        ) {
            let costs: Vec<[f64; 3]> = raw.iter().map(|r| [r[0] as f64, r[1] as f64, r[2] as f64]).collect();
            let mode_cost: Vec<f64> = w.iter().map(|x| *x as f64 * 0.5).collect();
            let settings = SearchSettings {
                inherit: flags & 1 != 0,
                lex_prune: flags & 2 != 0,
                cutoff: flags & 4 != 0,
                ..SearchSettings::default()
            };
            let warm: Vec<Mode> = warm.iter().map(|&i| Mode::from_index(i).unwrap()).collect();
            let mut search = Search::new(settings);
            let mut oracle = Rich { costs: &costs, lie, slack: 0.25, last: [0; MAX_SEGMENTS], calls: 0 };
            let res = search.solve_on(&mode_cost, &[&warm], 1, &mut oracle, &Monotonic);
            let (label, best, _) = enumerate(&mode_cost, &settings, synthetic(&costs, None)).unwrap();
            prop_assert!(res.certified && res.feasible);
            prop_assert!((res.objective - best).abs() <= 1e-9);
            prop_assert_eq!(res.label(), &label[..]);
        }

        #[test]
        fn a_node_limit_reports_a_valid_gap(
            raw in prop::collection::vec(prop::array::uniform3(0u8..20), 8),
            limit in 1usize..40,
            warm in prop::collection::vec(0u8..3, 8),
        ) {
            let costs: Vec<[f64; 3]> = raw.iter().map(|r| [r[0] as f64, r[1] as f64 * 0.7, r[2] as f64 * 1.3]).collect();
            let mode_cost = [0.0, 0.3, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0];
            let settings = SearchSettings { max_nodes: limit, ..SearchSettings::default() };
            let warm: Vec<Mode> = warm.iter().map(|&i| Mode::from_index(i).unwrap()).collect();
            let mut oracle = Rich { costs: &costs, lie: None, slack: 0.0, last: [0; MAX_SEGMENTS], calls: 0 };
            let res = Search::new(settings).solve_on(&mode_cost, &[&warm], 1, &mut oracle, &Monotonic);
            let (_, best, _) = enumerate(&mode_cost, &settings, synthetic(&costs, None)).unwrap();
            prop_assert!(res.lower_bound <= best + 1e-9, "lower bound {} above the optimum {}", res.lower_bound, best);
            if res.feasible {
                prop_assert!(res.objective >= best - 1e-9);
                prop_assert!(res.objective - best <= res.gap() + 1e-9, "gap {} < true gap {}", res.gap(), res.objective - best);
            }
            if res.certified {
                prop_assert!((res.objective - best).abs() <= 1e-9);
            }
        }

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
            let res = search.solve_on(&mode_cost, &[], 1, &mut synthetic(&costs, None), &Monotonic);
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
        let res =
            search.solve_on(&mode_cost, &[&warm], 1, &mut synthetic(&costs, Some((0, Mode::SlideLeft))), &Monotonic);
        let (label, best, _) =
            enumerate(&mode_cost, &SearchSettings::default(), synthetic(&costs, Some((0, Mode::SlideLeft)))).unwrap();
        assert_eq!(res.label(), &label[..]);
        assert!((res.objective - best).abs() < 1e-12);
        assert_ne!(res.label()[0], Mode::SlideLeft);
    }

    #[test]
    fn settings_are_validated() {
        assert!(SearchSettings::default().validate().is_ok());
        assert!(SearchSettings { budget: Some(0.0), ..SearchSettings::default() }.validate().is_err());
        assert!(SearchSettings { budget: Some(f64::NAN), ..SearchSettings::default() }.validate().is_err());
        assert!(SearchSettings { max_nodes: 0, ..SearchSettings::default() }.validate().is_err());
        assert!(SearchSettings { tie_rel: -1.0, ..SearchSettings::default() }.validate().is_err());
        assert!(SearchSettings { bound_tol: f64::INFINITY, ..SearchSettings::default() }.validate().is_err());
    }

    #[test]
    fn nothing_feasible_is_reported() {
        let mut search = Search::new(SearchSettings::default());
        let res = search.solve_on(&[0.0; 8], &[], 1, &mut |_: &[Option<Mode>]| QpValue::Infeasible, &Monotonic);
        assert!(!res.feasible);
        assert!(res.objective.is_infinite());
    }
}

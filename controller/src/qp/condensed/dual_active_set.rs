//! The dual active-set method of Goldfarb and Idnani ("A numerically stable dual method for solving
//! strictly convex quadratic programs", Math. Programming 27, 1983) for the condensed problem, in the
//! form of DAQP (Arnstrom, Bemporad and Axehill, "A dual active-set solver for embedded quadratic
//! programming using recursive LDL' updates", IEEE TAC 67(8), 2022), extended to the soft rows.
//!
//! Every bound is a one-sided constraint `a_c'u <= b_c` with a multiplier `lambda_c >= 0`; the primal
//! point follows from the multipliers, `u = -H^-1 (f + A'lambda)`. The iterate is always dual feasible;
//! a working set `W` holds the constraints whose multipliers may be positive, and an iteration either
//! steps to the minimiser of the dual over `W` (stopping where a multiplier reaches a limit: at zero
//! the constraint leaves `W`) or, once there, adds the most violated constraint. The dual objective
//! never increases and strictly decreases on every step that is not degenerate, so without degenerate
//! cycles the iteration ends (the caller's iteration limit bounds it in any case);
//! the working set's dual Hessian `K = A_W H^-1 A_W'` is kept as an updated `L D L'` factor
//! ([`working_set_factor`]) rather than factored again.
//!
//! A soft row's slack, minimised out of `l s + q s^2` (`s >= 0`), leaves the dual term
//! `(lambda - l)_+^2 / 4q`: with its multiplier in `[0, l]` a row in `W` sits on its bound (mode
//! [`Mode::OnBound`]); beyond `l` its slack is `(lambda - l) / 2q` and `1 / 2q` joins its diagonal of `K`
//! ([`Mode::Beyond`]). A step that carries a multiplier across `l` stops there and switches the mode.
//! `H` carries no penalty terms, so its Cholesky factor and the projected normals `L^-1 a_c` depend on
//! the base data only: the SQP passes of one call reuse them, and recompute only the safety rows'.
//!
//! A solution is accepted only after [`optimality_holds`] measures its KKT conditions.

mod working_set_factor;

use super::active_set::{ActiveSet, BoundState, RowState};
use super::kkt_check::{optimality_holds, tolerance_at, Candidate};
use super::{BaseKey, CondensedData};
use crate::qp::dense::{dot, dots, CholeskyFactor};
use working_set_factor::WorkingSetFactor;

/// A constraint whose pivot in `K` falls below this fraction of its own diagonal entry is linearly
/// dependent on the members before it (e.g. the step-1 `y` and `psi` rows and the first steering bound
/// all depend on `delta_0` only).
const DEPENDENT_PIVOT: f64 = 1e-10;

/// How a member of the working set enters the dual.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// On its bound: `a'u = b`, multiplier in `[0, l]` (`[0, inf)` for an input bound).
    OnBound,
    /// A soft row beyond its bound: multiplier `l + 2q s` above `l`, slack `s > 0`.
    Beyond,
}

/// One side of an input (`slot < n`) or soft row (`slot = n + r`): the upper one `g'u <= b`, or the lower
/// one `-g'u <= b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Constraint {
    slot: usize,
    upper: bool,
}

impl Constraint {
    fn sign(self) -> f64 {
        if self.upper {
            1.0
        } else {
            -1.0
        }
    }

    /// The row it bounds, if it is a row's side.
    fn row(self, data: &CondensedData) -> Option<usize> {
        self.slot.checked_sub(data.n)
    }

    /// `b_c`.
    fn bound(self, data: &CondensedData) -> f64 {
        match (self.row(data), self.upper) {
            (None, true) => data.upper[self.slot],
            (None, false) => -data.lower[self.slot],
            (Some(r), true) => data.row_upper[r] - data.row_offset[r],
            (Some(r), false) => data.row_offset[r] - data.row_lower[r],
        }
    }

    /// A soft row's penalty `(l, q)`; `None` for a hard input bound.
    fn penalty(self, data: &CondensedData) -> Option<(f64, f64)> {
        self.row(data).map(|r| (data.penalty_linear[r], data.penalty_quadratic[r]))
    }
}

/// A member of the working set with its multiplier.
#[derive(Debug, Clone, Copy)]
struct Member {
    constraint: Constraint,
    mode: Mode,
    lambda: f64,
}

impl Member {
    /// Its added diagonal entry of `K` and the matching right-hand side term (`1 / 2q` and `l / 2q`
    /// beyond a bound, nothing on it).
    fn slack_terms(self, data: &CondensedData) -> (f64, f64) {
        match (self.mode, self.constraint.penalty(data)) {
            (Mode::Beyond, Some((l, q))) => (0.5 / q, 0.5 * l / q),
            _ => (0.0, 0.0),
        }
    }
}

/// The working set's members, in a list whose copies keep its capacity (a derived clone of a `Vec` has
/// only its length), so the solves of a copied solver never allocate either.
#[derive(Debug)]
struct MemberList(Vec<Member>);

impl Clone for MemberList {
    fn clone(&self) -> Self {
        let mut members = Vec::with_capacity(self.0.capacity());
        members.extend_from_slice(&self.0);
        Self(members)
    }

    fn clone_from(&mut self, source: &Self) {
        self.0.clear();
        self.0.extend_from_slice(&source.0);
    }
}

impl std::ops::Deref for MemberList {
    type Target = Vec<Member>;
    fn deref(&self) -> &Vec<Member> {
        &self.0
    }
}

impl std::ops::DerefMut for MemberList {
    fn deref_mut(&mut self) -> &mut Vec<Member> {
        &mut self.0
    }
}

/// What a multiplier reaching a limit does to its member.
#[derive(Debug, Clone, Copy)]
enum Limit {
    /// Zero: the member leaves the working set.
    Leave,
    /// A soft row's `l` from below: it moves beyond its bound.
    ToBeyond,
    /// `l` from above: back onto its bound.
    ToBound,
}

impl Limit {
    /// The limit a multiplier moving by `change` reaches first in `mode` (with its value), if any.
    fn ahead(mode: Mode, change: f64, penalty: Option<(f64, f64)>) -> Option<(Limit, f64)> {
        match (mode, penalty) {
            (Mode::OnBound, _) if change < 0.0 => Some((Limit::Leave, 0.0)),
            (Mode::OnBound, Some((l, _))) if change > 0.0 => Some((Limit::ToBeyond, l)),
            (Mode::Beyond, Some((l, _))) if change < 0.0 => Some((Limit::ToBound, l)),
            _ => None,
        }
    }
}

/// The members `guess` asks for (an earlier solution's active set), each at the multiplier where its mode
/// begins; sides whose bound is absent (infinite) are left out.
fn guess_members<'a>(n: usize, data: &'a CondensedData, guess: &'a ActiveSet) -> impl Iterator<Item = Member> + 'a {
    let inputs = guess.inputs.iter().enumerate().filter_map(|(i, state)| match state {
        BoundState::Free => None,
        BoundState::AtUpper => Some((i, true, Mode::OnBound)),
        BoundState::AtLower => Some((i, false, Mode::OnBound)),
    });
    let rows = guess.rows.iter().enumerate().filter_map(move |(r, state)| match state {
        RowState::Free => None,
        RowState::AtUpper => Some((n + r, true, Mode::OnBound)),
        RowState::AtLower => Some((n + r, false, Mode::OnBound)),
        RowState::AboveUpper => Some((n + r, true, Mode::Beyond)),
        RowState::BelowLower => Some((n + r, false, Mode::Beyond)),
    });
    inputs.chain(rows).filter_map(move |(slot, upper, mode)| {
        let constraint = Constraint { slot, upper };
        if !constraint.bound(data).is_finite() {
            return None;
        }
        let lambda = match (mode, constraint.penalty(data)) {
            (Mode::Beyond, Some((l, _))) => l,
            _ => 0.0,
        };
        Some(Member { constraint, mode, lambda })
    })
}

/// What an iteration ended in.
enum Step {
    Continue,
    /// No constraint is violated at the minimiser of the dual over the working set.
    Optimal,
    /// Non-finite values, or a dual without minimiser (the primal is infeasible).
    Failed,
}

/// Workspace of the dual method, sized once.
#[derive(Clone)]
pub(super) struct DualActiveSet {
    n: usize,
    /// The Cholesky factor `L` of `H` and `L^-1 f`, for the base data of `factored_for`.
    hessian_factor: CholeskyFactor,
    factored_for: Option<BaseKey>,
    scaled_gradient: Vec<f64>,
    /// `L^-1 g` of each slot's normal `g` (`e_i` for input `i`, `g_r` for row `r`; `n` entries each) and
    /// its product with `L^-1 f`, valid where `projected_stamp` is recent enough: base slots from
    /// `factor_epoch` on, safety rows (rebuilt at every assembly) in the current `epoch` only.
    projected: Vec<f64>,
    projected_gradient: Vec<f64>,
    projected_stamp: Vec<u64>,
    /// Scratch of [`start_from`](Self::start_from): `(slot, first nonzero)` of each column to project (a
    /// full-length buffer, so that a copied solver has it too).
    pending_projections: Vec<(usize, usize)>,
    epoch: u64,
    factor_epoch: u64,
    members: MemberList,
    /// Scratch of [`settle_in_canonical_order`](Self::settle_in_canonical_order).
    canonical: MemberList,
    in_working_set: Vec<bool>,
    factor: WorkingSetFactor,
    /// Per member: the minimiser of the dual over the working set, then the step towards it.
    target: Vec<f64>,
    /// Scratch: `K`'s column of a joining constraint, then a direction along which `K` is singular.
    column: Vec<f64>,
    solution: Vec<f64>,
    input_multipliers: Vec<f64>,
    row_multipliers: Vec<f64>,
    /// `g_r'u` of every row, at the current primal point while `row_values_current`.
    row_values: Vec<f64>,
    row_values_current: bool,
    /// `|g_r|` of every row, valid where `row_norm_stamp` is recent enough (as `projected_stamp`).
    row_norms: Vec<f64>,
    row_norm_stamp: Vec<u64>,
    /// Of the KKT check.
    scratch: Vec<f64>,
}

impl DualActiveSet {
    pub fn new(n: usize, m: usize) -> Self {
        let slots = n + m;
        Self {
            n,
            hessian_factor: CholeskyFactor::new(n),
            factored_for: None,
            scaled_gradient: vec![0.0; n],
            projected: vec![0.0; slots * n],
            projected_gradient: vec![0.0; slots],
            projected_stamp: vec![0; slots],
            pending_projections: vec![(0, 0); slots],
            epoch: 0,
            factor_epoch: 0,
            members: MemberList(Vec::with_capacity(slots)),
            canonical: MemberList(Vec::with_capacity(slots)),
            in_working_set: vec![false; slots],
            factor: WorkingSetFactor::new(slots),
            target: vec![0.0; slots],
            column: vec![0.0; slots],
            solution: vec![0.0; n],
            input_multipliers: vec![0.0; n],
            row_multipliers: vec![0.0; m],
            row_values: vec![0.0; m],
            row_values_current: false,
            row_norms: vec![0.0; m],
            row_norm_stamp: vec![0; m],
            scratch: vec![0.0; 2 * n + m],
        }
    }

    /// The inputs of the last solve: the optimum when [`solve`](Self::solve) returned it accepted.
    pub fn solution(&self) -> &[f64] {
        &self.solution
    }

    /// Up to `limit` iterations from the working set `guess` (an earlier solution's active set: each of
    /// its members joins that is independent of those before it). Returns whether the result passed the
    /// KKT check (then [`solution`](Self::solution) is the optimum and `guess` its active set; `guess`
    /// holds the final working set whenever the iteration ended at a minimiser) and the iterations done.
    pub fn solve(&mut self, data: &CondensedData, guess: &mut ActiveSet, limit: u32, tolerance: f64) -> (bool, u32) {
        self.epoch += 1;
        self.row_values_current = false;
        if data.base.is_none() || self.factored_for != data.base {
            self.hessian_factor.matrix_mut().copy_from_slice(&data.hessian);
            if !self.hessian_factor.factorise() {
                self.factored_for = None;
                return (false, 0);
            }
            self.scaled_gradient.copy_from_slice(&data.gradient);
            self.hessian_factor.forward_substitute(&mut self.scaled_gradient);
            self.factored_for = data.base;
            self.factor_epoch = self.epoch;
        }
        self.start_from(data, guess);
        for iteration in 1..=limit {
            match self.iterate(data, tolerance) {
                Step::Continue => {}
                Step::Optimal => {
                    if !self.settle_in_canonical_order(data) {
                        return (false, iteration);
                    }
                    self.write_active_set(guess);
                    return (self.accepted(data, tolerance), iteration);
                }
                Step::Failed => return (false, iteration),
            }
        }
        (false, limit)
    }

    /// The working set of `guess`, each member at the multiplier where its mode begins.
    fn start_from(&mut self, data: &CondensedData, guess: &ActiveSet) {
        self.empty_working_set();
        // The members' projections first, side by side: each is a chain of dependent divisions and
        // subtractions, and chains that do not wait on each other overlap.
        let mut pending = 0;
        for member in guess_members(self.n, data, guess) {
            let slot = member.constraint.slot;
            if !self.projection_current(data, slot) {
                let first_nonzero = self.prepare_projection(data, slot);
                self.pending_projections[pending] = (slot, first_nonzero);
                pending += 1;
            }
        }
        self.hessian_factor.forward_substitute_columns(&mut self.projected, &self.pending_projections[..pending]);
        for j in 0..pending {
            self.finish_projection(self.pending_projections[j].0);
        }
        for member in guess_members(self.n, data, guess) {
            self.try_join(data, member);
        }
    }

    /// One step towards the minimiser of the dual over the working set, or, at it, one constraint added.
    fn iterate(&mut self, data: &CondensedData, tolerance: f64) -> Step {
        if !self.minimise_over_working_set(data) {
            return Step::Failed;
        }
        // The longest step towards it that keeps every multiplier within its mode's range.
        let mut step = 1.0;
        let mut blocking = None;
        for (j, member) in self.members.iter().enumerate() {
            self.target[j] -= member.lambda;
            let change = self.target[j];
            if let Some((limit, at)) = Limit::ahead(member.mode, change, member.constraint.penalty(data)) {
                let reach = ((at - member.lambda) / change).max(0.0);
                if reach < step {
                    step = reach;
                    blocking = Some((j, limit, at));
                }
            }
        }
        for (member, change) in self.members.iter_mut().zip(&self.target) {
            member.lambda += step * change;
        }
        if let Some((j, limit, at)) = blocking {
            self.members[j].lambda = at;
            return self.reach_limit(data, j, limit);
        }
        self.primal_point(None);
        match self.most_violated(data, tolerance) {
            None => Step::Optimal,
            Some(constraint) => self.join(data, Member { constraint, mode: Mode::OnBound, lambda: 0.0 }),
        }
    }

    /// `target` = the multipliers minimising the dual over the working set in the members' modes:
    /// `K lambda = -(b + A H^-1 f) + l / 2q` (the last term for members beyond a bound). `false` if not
    /// finite.
    fn minimise_over_working_set(&mut self, data: &CondensedData) -> bool {
        let k = self.members.len();
        for (j, member) in self.members.iter().enumerate() {
            let c = member.constraint;
            let (_, slack_rhs) = member.slack_terms(data);
            self.target[j] = -(c.bound(data) + c.sign() * self.projected_gradient[c.slot]) + slack_rhs;
        }
        self.factor.solve(&mut self.target[..k]);
        self.target[..k].iter().all(|t| t.is_finite())
    }

    /// Member `j`'s multiplier has reached `limit`.
    fn reach_limit(&mut self, data: &CondensedData, j: usize, limit: Limit) -> Step {
        let mut member = self.leave(j);
        match limit {
            Limit::Leave => Step::Continue,
            Limit::ToBeyond => {
                member.mode = Mode::Beyond;
                // Its slack term makes the new pivot at least 1 / 2q: never dependent.
                if self.try_join(data, member) {
                    Step::Continue
                } else {
                    Step::Failed
                }
            }
            Limit::ToBound => {
                member.mode = Mode::OnBound;
                self.join(data, member)
            }
        }
    }

    /// `joining` enters the working set. If it depends on the members on their bounds, `K` is singular
    /// along `(p, 1)`, `p = -K^-1 k_c`, and the dual is linear along it: the multipliers move along it
    /// (in the direction in which the dual does not increase) until one reaches a limit, which makes room.
    fn join(&mut self, data: &CondensedData, mut joining: Member) -> Step {
        // Each round frees one member or ends; a bound keeps a numerically confused set finite.
        for _ in 0..=self.members.len() + 1 {
            if self.try_join(data, joining) {
                return Step::Continue;
            }
            let k = self.members.len();
            for c in &mut self.column[..k] {
                *c = -*c;
            }
            self.factor.solve(&mut self.column[..k]);
            // Slope of the dual along (p, 1): its gradient is the primal residual `b - a'u` for members on
            // their bounds (members beyond a bound do not move: K is positive definite on them).
            self.primal_point(Some(joining));
            let mut slope = self.residual(data, joining.constraint);
            for (member, p) in self.members.iter().zip(&self.column) {
                if member.mode == Mode::OnBound {
                    slope += p * self.residual(data, member.constraint);
                }
            }
            // Along a flat direction a constraint at zero moves up: moving down would end it at once.
            let direction = if slope < 0.0 || (slope == 0.0 && joining.lambda == 0.0) { 1.0 } else { -1.0 };
            let mut reach = f64::INFINITY;
            let mut blocking = None;
            let own = Limit::ahead(joining.mode, direction, joining.constraint.penalty(data));
            if let Some((limit, at)) = own {
                reach = ((at - joining.lambda) * direction).max(0.0);
                blocking = Some((None, limit, at));
            }
            for (j, member) in self.members.iter().enumerate() {
                let change = direction * self.column[j];
                if member.mode == Mode::Beyond || change == 0.0 {
                    continue;
                }
                if let Some((limit, at)) = Limit::ahead(member.mode, change, member.constraint.penalty(data)) {
                    let distance = ((at - member.lambda) / change).max(0.0);
                    if distance < reach {
                        reach = distance;
                        blocking = Some((Some(j), limit, at));
                    }
                }
            }
            let Some((blocker, limit, at)) = blocking else {
                return Step::Failed;
            };
            for (j, member) in self.members.iter_mut().enumerate() {
                if member.mode == Mode::OnBound {
                    member.lambda += reach * direction * self.column[j];
                }
            }
            joining.lambda += reach * direction;
            match blocker {
                None => {
                    joining.lambda = at;
                    return match limit {
                        Limit::Leave => Step::Continue,
                        _ => {
                            joining.mode = Mode::Beyond;
                            if self.try_join(data, joining) {
                                Step::Continue
                            } else {
                                Step::Failed
                            }
                        }
                    };
                }
                Some(j) => {
                    self.members[j].lambda = at;
                    if let Step::Failed = self.reach_limit(data, j, limit) {
                        return Step::Failed;
                    }
                }
            }
        }
        Step::Failed
    }

    /// Appends `member` to the working set if its column of `K` is independent of the members'; leaves
    /// that column in `self.column` either way.
    fn try_join(&mut self, data: &CondensedData, member: Member) -> bool {
        let c = member.constraint;
        self.project(data, c.slot);
        let n = self.n;
        let (members, projected) = (&self.members, &self.projected);
        let own = &projected[c.slot * n..(c.slot + 1) * n];
        let k = members.len();
        dots(|j| &projected[members[j].constraint.slot * n..], |_| n, own, &mut self.column[..k]);
        for (entry, other) in self.column.iter_mut().zip(members.iter()) {
            *entry *= c.sign() * other.constraint.sign();
        }
        let (slack_diagonal, _) = member.slack_terms(data);
        let diagonal = dot(own, own, n) + slack_diagonal;
        // A member beyond its bound adds its slack term to its pivot, so it is never dependent; any
        // positive pivot will do (a relative test could refuse it where 1/2q is small next to a'H^-1a).
        let relative_pivot = if slack_diagonal > 0.0 { 0.0 } else { DEPENDENT_PIVOT };
        if !self.factor.append(&self.column[..k], diagonal, relative_pivot) {
            return false;
        }
        self.members.push(member);
        self.in_working_set[c.slot] = true;
        true
    }

    /// No members, no factor.
    fn empty_working_set(&mut self) {
        for member in self.members.iter() {
            self.in_working_set[member.constraint.slot] = false;
        }
        self.members.clear();
        self.factor.clear();
    }

    /// Removes member `j` and returns it.
    fn leave(&mut self, j: usize) -> Member {
        self.factor.remove(j);
        let member = self.members.remove(j);
        self.in_working_set[member.constraint.slot] = false;
        member
    }

    /// Makes `L^-1 g` of `slot` current.
    fn project(&mut self, data: &CondensedData, slot: usize) {
        if self.projection_current(data, slot) {
            return;
        }
        let first_nonzero = self.prepare_projection(data, slot);
        let n = self.n;
        self.hessian_factor.forward_substitute_from(&mut self.projected[slot * n..(slot + 1) * n], first_nonzero);
        self.finish_projection(slot);
    }

    fn projection_current(&self, data: &CondensedData, slot: usize) -> bool {
        self.projected_stamp[slot] >= self.valid_from(data, slot)
    }

    /// Writes `slot`'s normal into its column of `projected`, returning its first nonzero entry.
    fn prepare_projection(&mut self, data: &CondensedData, slot: usize) -> usize {
        let n = self.n;
        let column = &mut self.projected[slot * n..(slot + 1) * n];
        column.fill(0.0);
        match slot.checked_sub(n) {
            None => {
                column[slot] = 1.0;
                slot
            }
            Some(r) => {
                column[..data.row_len[r]].copy_from_slice(&data.row(r)[..data.row_len[r]]);
                0
            }
        }
    }

    /// After the forward substitution of `slot`'s column: its product with `L^-1 f`, and its stamp.
    fn finish_projection(&mut self, slot: usize) {
        let n = self.n;
        self.projected_gradient[slot] = dot(&self.projected[slot * n..(slot + 1) * n], &self.scaled_gradient, n);
        self.projected_stamp[slot] = self.epoch;
    }

    /// The first solve whose values of `slot` are still current: base slots from `factor_epoch` on (their
    /// data changes with the base), safety rows (rebuilt at every assembly) in the current `epoch` only.
    fn valid_from(&self, data: &CondensedData, slot: usize) -> u64 {
        if slot >= self.n + data.first_safety_row() {
            self.epoch
        } else {
            self.factor_epoch
        }
    }

    /// `|g_r|`, computed once per validity period of the row (`most_violated` asks for the rows it finds
    /// violated at every iteration).
    fn row_norm(&mut self, data: &CondensedData, r: usize) -> f64 {
        if self.row_norm_stamp[r] < self.valid_from(data, self.n + r) {
            let (g, len) = (data.row(r), data.row_len[r]);
            self.row_norms[r] = dot(g, g, len).sqrt();
            self.row_norm_stamp[r] = self.epoch;
        }
        self.row_norms[r]
    }

    /// `u = -H^-1 (f + A_W' lambda_W)` (and `extra`'s term, for a constraint about to join).
    fn primal_point(&mut self, extra: Option<Member>) {
        let n = self.n;
        self.row_values_current = false;
        self.solution.copy_from_slice(&self.scaled_gradient);
        for member in self.members.iter().chain(extra.as_ref()) {
            let weight = member.constraint.sign() * member.lambda;
            if weight != 0.0 {
                let slot = member.constraint.slot;
                for (u, p) in self.solution.iter_mut().zip(&self.projected[slot * n..(slot + 1) * n]) {
                    *u += weight * p;
                }
            }
        }
        self.hessian_factor.backward_substitute(&mut self.solution);
        for u in &mut self.solution {
            *u = -*u;
        }
    }

    /// `b_c - a_c'u` at the current primal point.
    fn residual(&self, data: &CondensedData, c: Constraint) -> f64 {
        let value = match c.row(data) {
            None => self.solution[c.slot],
            Some(r) => dot(data.row(r), &self.solution, data.row_len[r]),
        };
        c.bound(data) - c.sign() * value
    }

    /// The constraint outside the working set violated by the most per unit of its normal, beyond the
    /// primal tolerance of its bound. A row no input moves is never chosen (its penalty is a constant).
    fn most_violated(&mut self, data: &CondensedData, tolerance: f64) -> Option<Constraint> {
        let n = self.n;
        data.row_values(&self.solution, &mut self.row_values);
        self.row_values_current = true;
        let mut worst: Option<(f64, Constraint)> = None;
        let mut offer = |violation: f64, constraint: Constraint| {
            if worst.is_none_or(|(w, _)| violation > w) {
                worst = Some((violation, constraint));
            }
        };
        for i in 0..n {
            if self.in_working_set[i] {
                continue;
            }
            let (u, lo, hi) = (self.solution[i], data.lower[i], data.upper[i]);
            if u > hi + tolerance_at(tolerance, hi) {
                offer(u - hi, Constraint { slot: i, upper: true });
            } else if u < lo - tolerance_at(tolerance, lo) {
                offer(lo - u, Constraint { slot: i, upper: false });
            }
        }
        for r in 0..data.n_rows() {
            if self.in_working_set[n + r] {
                continue;
            }
            let value = self.row_values[r] + data.row_offset[r];
            let (lo, hi) = (data.row_lower[r], data.row_upper[r]);
            let (violation, upper) = if value > hi + tolerance_at(tolerance, hi) {
                (value - hi, true)
            } else if value < lo - tolerance_at(tolerance, lo) {
                (lo - value, false)
            } else {
                continue;
            };
            let norm = self.row_norm(data, r);
            if norm > 0.0 {
                offer(violation / norm, Constraint { slot: n + r, upper });
            }
        }
        worst.map(|(_, c)| c)
    }

    /// Solves the optimal working set once more with its members in slot order, unless they already are:
    /// the factor's order depends on the path the iteration took, and with it the rounding, so without
    /// this a warm and a cold start would reach the same optimum in different last digits (which a
    /// closed loop amplifies). The same set is independent in any order; `false` if rounding says not.
    fn settle_in_canonical_order(&mut self, data: &CondensedData) -> bool {
        let key = |m: &Member| (m.constraint.slot, m.constraint.upper);
        if self.members.is_sorted_by_key(key) {
            return true;
        }
        self.canonical.clone_from(&self.members);
        self.canonical.sort_unstable_by_key(key);
        self.empty_working_set();
        for j in 0..self.canonical.len() {
            if !self.try_join(data, self.canonical[j]) {
                return false;
            }
        }
        if !self.minimise_over_working_set(data) {
            return false;
        }
        for (member, &lambda) in self.members.iter_mut().zip(&self.target) {
            member.lambda = lambda;
        }
        self.primal_point(None);
        true
    }

    /// The working set as an active set (the next call's warm start).
    fn write_active_set(&self, guess: &mut ActiveSet) {
        guess.clear();
        let n = self.n;
        for member in self.members.iter() {
            let Constraint { slot, upper } = member.constraint;
            match slot.checked_sub(n) {
                None => guess.inputs[slot] = if upper { BoundState::AtUpper } else { BoundState::AtLower },
                Some(r) => {
                    guess.rows[r] = match (member.mode, upper) {
                        (Mode::OnBound, true) => RowState::AtUpper,
                        (Mode::OnBound, false) => RowState::AtLower,
                        (Mode::Beyond, true) => RowState::AboveUpper,
                        (Mode::Beyond, false) => RowState::BelowLower,
                    }
                }
            }
        }
    }

    /// The KKT check of the current primal point with the working set's multipliers.
    fn accepted(&mut self, data: &CondensedData, tolerance: f64) -> bool {
        let n = self.n;
        self.input_multipliers.fill(0.0);
        self.row_multipliers.fill(0.0);
        for member in self.members.iter() {
            let y = member.constraint.sign() * member.lambda;
            match member.constraint.slot.checked_sub(n) {
                None => self.input_multipliers[member.constraint.slot] += y,
                Some(r) => self.row_multipliers[r] += y,
            }
        }
        let candidate = Candidate {
            inputs: &self.solution,
            input_multipliers: &self.input_multipliers,
            row_multipliers: &self.row_multipliers,
            row_values: self.row_values_current.then_some(self.row_values.as_slice()),
        };
        optimality_holds(data, &candidate, tolerance, &mut self.scratch)
    }
}

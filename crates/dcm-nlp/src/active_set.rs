//! The equality-constrained QP (EQP) of an SQP step on a predicted active set.
//!
//! Clarabel solves each step's QP by an interior point of its own (30–40 iterations on a
//! transcription) and needs P convex on the whole space, which the exact Hessian of a
//! transcription is not. Near a solution the active set of the step's QP stops changing, and
//! then the QP's solution is that of one linear system,
//!
//! ```text
//! [ H + δD   A_Wᵀ  ] [ d ]   [ −g  ]
//! [ A_W    −δ_c I ] [ y ] = [ b_W ]
//! ```
//!
//! over the QP's rows W held active (equalities, and the inequality rows and bounds the
//! prediction names; the two sides of a two-sided row share one row of the system), with the
//! Hessian as it is — not made convex, as Clarabel needs it: this
//! is the step of the non-convex QP on that set, as in SQP+ (Morales, Nocedal & Wu 2012) and
//! the EQP phase of SLIQP methods. With the small δ_c the system is quasi-definite when
//! H + δD is positive definite, so QDLDL's LDLᵀ without pivoting (AMD order from a pattern
//! built once) is stable and its pivots show whether it is; δ is raised until it is. D scales
//! the shift per variable as Marquardt scaled Levenberg's, max(1, |H_jj| / SHIFT_SCALE_FLOOR):
//! a contact angle with a curvature of −5.5e3 (a box's corner) is held by its own shift rather
//! than one that damps every variable as much (docs/nlp.md). (An
//! augmentation ρ A_WᵀA_W, which would ask for curvature only on the null space of A_W, made
//! no difference on the bench or the whole paths — the same iterations for ρ = 0 and 1 — and
//! makes the system denser: it is left out.)
//!
//! While the QP's Hessian and rows are the same (the sets one `solve` tries, and the calls that
//! change only the right-hand side: a second-order correction, a retry on another set, the EQP
//! on Clarabel's set), the rows that changed since the last factorisation border it (a Schur
//! complement of at most `SCHUR_ROWS` rows) instead of a factorisation afresh: the same steps,
//! a few per cent fewer instructions on the bench (QDLDL factorises this system in about seven
//! times a solve's time, and each changed row costs a solve).
//!
//! The solution is used only when it is the QP's: the inactive rows hold, the active
//! inequalities' multipliers are not negative, and the residuals of the system are small.
//! Otherwise the caller solves the QP with Clarabel, and that solution names the next
//! prediction.

use crate::problem::Problem;
use crate::qp::{QpRow, StepQp};
use crate::sparse::SymmetricSystem;

/// Iterative refinement steps at most per EQP solve.
const REFINEMENTS: usize = 10;

/// Rows at most changed from the factorised set before the system is factorised afresh: each
/// one costs a solve with the factor when it changes and a dense column in every later solve.
const SCHUR_ROWS: usize = 24;

/// Rows at most joining the border in one change: each costs a solve with the factor, so a
/// change of more is factorised afresh (about eight solves' time). 8 against 24: −3 % of the
/// bench's instructions (docs/nlp.md); 5 and 12 measured as 8 within 0.5 %.
const NEW_COLUMNS: usize = 8;

/// The curvature below which a variable's shift is δ alone: above it, δ·|H_jj| / 0.03
/// (Marquardt's scaling, in units of this floor). Measured against 10, 1, 0.1, 0.01, 1e-3
/// and 1e-4 (docs/nlp.md): smaller floors take fewer iterations on the bench but stall
/// `push_box_single_arm` near its solution, where a shift stays needed.
const SHIFT_SCALE_FLOOR: f64 = 0.03;

/// Row changes at most in the dual active-set method that follows a primal-dual loop that did
/// not settle (each one a solve with the last factorisation, and a factorisation every
/// `SCHUR_ROWS` rows; a Clarabel QP costs 15–40 factorisations of a larger system). 60 against
/// 30: fewer Clarabel QPs on the bench and `rotate_ball_bimanual`; 120 against 60 (with the
/// multipliers moved with the step): no Clarabel QP left in the bench's cold solves, the same
/// iterations, `changes_4` −10 % instructions, the other paths −6 to +5 %; 200 as 120
/// (docs/nlp.md).
const DUAL_CHANGES: usize = 120;

/// Where a value of the KKT matrix comes from.
#[derive(Clone, Copy, Debug)]
enum Entry {
    /// The Hessian nonzero of that index.
    Hessian(usize),
    /// Variable j's primal diagonal: its shift δ·D_jj.
    PrimalDiagonal(usize),
    /// The system row's nonzero of A (index into A's values): in the system when the row is
    /// active.
    Row(usize, usize),
    /// A system row's diagonal: −δ_c when active, −1 (its multiplier zero) when not.
    RowDiagonal(usize),
}

/// The outcome of an EQP solve that held: the step and the QP duals (per QP row, Clarabel's
/// sign convention: P d + q + Aᵀ z = 0, z ≥ 0 on inequality rows).
pub(crate) struct ActiveSetStep {
    pub d: Vec<f64>,
    pub z: Vec<f64>,
    pub delta: f64,
}

/// A set of an active-set loop whose EQP solved, its solution and shift, and the rows tried
/// joining it one at a time.
#[derive(Clone)]
struct Solved {
    set: Vec<bool>,
    d: Vec<f64>,
    z: Vec<f64>,
    delta: f64,
    tried: Vec<usize>,
}

/// The rows changed since the system was last factorised (on `base`, at `delta`), as a border
/// of that factorisation: the solution on the current set is the bordered system's, through the
/// dense Schur complement S = D − Vᵀ K_B⁻¹ V of the border (Gill, Murray, Saunders & Wright's
/// Schur-complement update for active-set QP). A joining row's border column is its row of A
/// (its old, decoupled slot held at zero), a leaving row's the unit vector on its slot (its
/// multiplier held at zero, its equation absorbed). By Haynsworth, the current system's
/// positive pivots are the base's plus S's, less one per leaving row.
struct SchurUpdate {
    base: Vec<bool>,
    delta: f64,
    /// The QP's Hessian and constraint values the base was factorised with: the border holds
    /// across `solve` calls while they are the same (a second-order correction, a retry on
    /// another set, the EQP on Clarabel's set change only the right-hand side).
    hessian: Vec<f64>,
    constraints: Vec<f64>,
    /// The changed rows, in the order they changed, and whether each joins.
    rows: Vec<(usize, bool)>,
    /// A joining row's nonzeros (column, value); none for a leaving row.
    entries: Vec<Vec<(usize, f64)>>,
    /// K_B⁻¹ v per changed row.
    columns: Vec<Vec<f64>>,
    /// S's LDLᵀ without pivoting, in the rows' order: L row-major below the diagonal, and D.
    l: Vec<f64>,
    d: Vec<f64>,
}

impl SchurUpdate {
    /// No rows changed from `base`, factorised at `delta`.
    fn fresh(base: &[bool], delta: f64, hessian: &[f64], constraints: &[f64]) -> Self {
        Self {
            base: base.to_vec(),
            delta,
            hessian: hessian.to_vec(),
            constraints: constraints.to_vec(),
            rows: Vec::new(),
            entries: Vec::new(),
            columns: Vec::new(),
            l: Vec::new(),
            d: Vec::new(),
        }
    }
}

/// The KKT system of the EQP over every QP row, with the pattern of every row fixed once, so
/// that a different active set is only different values.
pub(crate) struct ActiveSetKkt {
    n: usize,
    rows: usize,
    /// Per QP row: its nonzeros of A (column, index into A's values).
    by_row: Vec<Vec<(usize, usize)>>,
    /// Whether the QP row is an equality (always active).
    equality: Vec<bool>,
    system: SymmetricSystem<Entry>,
    /// δ_c: the rows' regularisation.
    row_regularisation: f64,
    /// The Hessian's nonzeros (row, column), one per symmetric pair.
    hessian_pattern: Vec<(usize, usize)>,
    /// The shift δ of the last system that was quasi-definite.
    last_delta: f64,
    /// Marquardt's scaling of the shift: per variable, max(1, |H_jj| / SHIFT_SCALE_FLOOR) of
    /// the Hessian the system was last filled with, so that the shift is δ·D rather than δ·I.
    shift_scale: Vec<f64>,
    /// Per variable, its diagonal entry in the Hessian's values, if it has one.
    hessian_diagonal: Vec<Option<usize>>,
    /// The last factorisation that was quasi-definite and the rows changed since (while the
    /// QP's Hessian and rows are the ones it was factorised with).
    update: Option<SchurUpdate>,
    /// The system's rows: the two sides of a two-sided row, or of a variable bounded on both
    /// sides, share one (they are never active together), so that the system is not twice
    /// their pattern and fill. Per QP row, its system row and the sign of its entries against
    /// the system row's (−1 for a lower side in its upper side's row: the same equation, its
    /// right-hand side and multiplier negated; a switch of sides changes no matrix value).
    system_row: Vec<usize>,
    system_sign: Vec<f64>,
    system_rows: usize,
    /// Per system row, its nonzeros of A (column, index into A's values): its first side's.
    system_by_row: Vec<Vec<(usize, usize)>>,
    /// Per system row, where its entries of A (index into A's values) and its diagonal sit in
    /// the system's values.
    row_values: Vec<Vec<(usize, usize)>>,
    row_diagonal: Vec<usize>,
    /// The system rows the values were last filled for (at the data and δ of `update`, when
    /// there is one).
    filled: Vec<bool>,
}

impl ActiveSetKkt {
    pub fn new(problem: &Problem, qp: &StepQp) -> Result<Self, String> {
        let n = problem.num_variables();
        let (a, layout) = (qp.constraint_matrix(), &qp.layout);
        let rows = layout.rows() - layout.slacks;
        let mut by_row: Vec<Vec<(usize, usize)>> = vec![Vec::new(); rows];
        for col in 0..n {
            for k in a.colptr[col]..a.colptr[col + 1] {
                if a.rowval[k] < rows {
                    by_row[a.rowval[k]].push((col, k));
                }
            }
        }
        let equality = layout.qp_rows().map(|r| matches!(r, QpRow::Equality(_) | QpRow::Fixed(_))).collect();
        // The layout puts every upper side before the lower sides.
        let (mut system_row, mut system_sign) = (vec![0; rows], vec![1.0; rows]);
        let mut system_by_row: Vec<Vec<(usize, usize)>> = Vec::new();
        let (mut upper_of_row, mut upper_of_variable) = (vec![None; problem.num_constraints()], vec![None; n]);
        for (r, kind) in layout.qp_rows().enumerate() {
            let shared = match kind {
                QpRow::Lower(i) => upper_of_row[i],
                QpRow::VariableLower(j) => upper_of_variable[j],
                _ => None,
            };
            if let Some(at) = shared {
                (system_row[r], system_sign[r]) = (at, -1.0);
                continue;
            }
            system_row[r] = system_by_row.len();
            match kind {
                QpRow::Upper(i) => upper_of_row[i] = Some(system_row[r]),
                QpRow::VariableUpper(j) => upper_of_variable[j] = Some(system_row[r]),
                _ => {}
            }
            system_by_row.push(by_row[r].clone());
        }
        let system_rows = system_by_row.len();
        let mut triplets: Vec<(usize, usize, Entry)> = Vec::new();
        for j in 0..n {
            triplets.push((j, j, Entry::PrimalDiagonal(j)));
        }
        for (k, (&r, &c)) in problem.hess_rows.iter().zip(&problem.hess_cols).enumerate() {
            triplets.push((r.min(c), r.max(c), Entry::Hessian(k)));
        }
        for (row, entries) in system_by_row.iter().enumerate() {
            for &(c, k) in entries {
                triplets.push((c, n + row, Entry::Row(row, k)));
            }
            triplets.push((n + row, n + row, Entry::RowDiagonal(row)));
        }
        let system = SymmetricSystem::new(n + system_rows, triplets).map_err(|e| format!("active-set system: {e}"))?;
        let mut row_values = vec![Vec::new(); system_rows];
        let mut row_diagonal = vec![0; system_rows];
        for &(at, entry) in &system.sources {
            match entry {
                Entry::Row(row, k) => row_values[row].push((at, k)),
                Entry::RowDiagonal(row) => row_diagonal[row] = at,
                Entry::Hessian(_) | Entry::PrimalDiagonal(_) => {}
            }
        }
        Ok(Self {
            system_row,
            system_sign,
            system_rows,
            system_by_row,
            row_values,
            row_diagonal,
            filled: vec![false; system_rows],
            n,
            rows,
            by_row,
            equality,
            system,
            row_regularisation: 1e-8,
            hessian_pattern: problem.hess_rows.iter().copied().zip(problem.hess_cols.iter().copied()).collect(),
            last_delta: 0.0,
            shift_scale: vec![1.0; n],
            hessian_diagonal: {
                let mut diagonal = vec![None; n];
                for (k, (&r, &c)) in problem.hess_rows.iter().zip(&problem.hess_cols).enumerate() {
                    if r == c {
                        diagonal[r] = Some(k);
                    }
                }
                diagonal
            },
            update: None,
        })
    }

    /// The QP rows a QP solution holds active: the equalities, and each inequality whose
    /// multiplier exceeds its slack (the usual identification from an interior-point
    /// solution, where one of the pair goes to zero).
    /// Within `margin`, a row on the fence keeps its state.
    pub fn identify(&self, qp: &StepQp, d: &[f64], z: &[f64], margin: f64) -> Vec<bool> {
        (0..self.rows)
            .map(|row| {
                if self.equality[row] {
                    return true;
                }
                let slack = self.slack(qp, d, row);
                // Held if its multiplier exceeds its slack; a violated row (slack < 0) too.
                if z[row] != 0.0 { z[row] - slack > -margin } else { slack < -margin }
            })
            .collect()
    }

    /// Solves the QP as `qp` holds it now (A, b, q and the Hessian in its un-augmented form)
    /// by EQPs from the active set `active`: each EQP's solution names the next set the way
    /// [`identify`](Self::identify) does (a primal-dual active-set step: a violated row joins,
    /// a row whose multiplier turns negative leaves), until the set repeats and the solution
    /// is the QP's, at most `max_sets` sets. Each EQP from the shift `delta` or a third of the
    /// last one needed, whichever is more (raised ×10, from 1e-4, up to `max_delta` until the
    /// system is quasi-definite and solved accurately). A set the step cannot meet (no shift
    /// solves its system) falls back to the last set that solved, the most violated row not
    /// yet tried joining it alone. When the loop does not settle within `max_sets` sets (it
    /// can cycle: H is not convex and every violated row joins at once), the dual active-set
    /// method goes on from the set that solved whose solution asked for the fewest changes.
    /// `active` ends as the last set tried.
    /// `None` when the first set cannot be solved, or neither finds the QP's solution.
    pub fn solve(
        &mut self,
        qp: &StepQp,
        active: &mut Vec<bool>,
        delta: f64,
        max_delta: f64,
        tolerance: f64,
        max_sets: usize,
    ) -> Option<ActiveSetStep> {
        let mut delta = delta;
        let scale = self.data_scale(qp);
        // The last set that solved (where a set the step cannot meet falls back to), and the
        // one whose solution asked for the fewest changes, with their number (where the dual
        // method starts).
        let mut solved: Option<Solved> = None;
        let mut nearest: Option<(usize, Solved)> = None;
        for _ in 0..max_sets {
            let Some((d, z, shift)) = self.equality_step(qp, active, delta, max_delta) else {
                // The set holds rows the step cannot meet together: back to the last set that
                // solved, with the most violated row not yet tried joining it alone (the
                // step of a primal active-set method) and the negative multipliers leaving.
                let Solved { set: last, d, z, tried, .. } = solved.as_mut()?;
                let mut next = self.identify(qp, d, z, dual_tolerance(tolerance, z));
                let joining: Vec<usize> = (0..self.rows).filter(|&r| next[r] && !last[r]).collect();
                let pick = joining
                    .iter()
                    .copied()
                    .filter(|r| !tried.contains(r))
                    .max_by(|&a, &b| self.violation(qp, d, a).total_cmp(&self.violation(qp, d, b)));
                // Every row tried: the dual method takes over, as after a loop that did not settle.
                let Some(pick) = pick else { break };
                tried.push(pick);
                joining.iter().filter(|&&r| r != pick).for_each(|&r| next[r] = false);
                *active = next;
                continue;
            };
            delta = shift;
            // The margin no wider than the sign test of `holds`: a row kept for a multiplier
            // negative within the margin but beyond that test would name a set that never
            // holds (on `goal_90`, five Clarabel QPs in a row over multipliers of −2e-8
            // against a test of 1e-9).
            let next = self.identify(qp, &d, &z, (tolerance * scale).min(dual_tolerance(tolerance, &z)));
            if next == *active && self.holds(qp, active, &d, &z, delta, tolerance) {
                return Some(ActiveSetStep { d, z, delta });
            }
            if next == *active {
                return None;
            }
            let changes = (0..self.rows).filter(|&r| next[r] != active[r]).count();
            let this = Solved { set: active.clone(), d, z, delta, tried: Vec::new() };
            if nearest.as_ref().is_none_or(|(fewest, _)| changes < *fewest) {
                nearest = Some((changes, this.clone()));
            }
            solved = Some(this);
            *active = next;
        }
        // The dual method mends one row per change: from the set nearest the QP's solution, where
        // the loop may have gone on to sets further from it (on `changes_4`, 4, 9, 10, then 15 to
        // 41 changes asked).
        let (_, from) = nearest?;
        self.dual_active_set(qp, from, max_delta, tolerance, DUAL_CHANGES, active)
    }

    /// Goldfarb & Idnani's dual active-set method on the QP with H + δD, from a set whose EQP
    /// solved: the negative multipliers leave one at a time, then the most violated row joins,
    /// its multiplier raised from zero along the direction that keeps the set's rows active
    /// and stationarity, until the row holds or an active row's multiplier reaches zero (that
    /// row leaves, and the joining row goes on). Each change keeps the iterate dual feasible,
    /// so unlike the primal-dual loop it does not cycle, as long as H + δD is positive
    /// definite on the set's null space; where a row leaving makes the factorisation show it
    /// is not, δ is raised ×10 (up to `max_delta`) and the method starts again from that
    /// set's EQP. `active` ends as the last set; `None` after `max_changes` changes, when the
    /// QP's rows contradict, or at once when the start has more than `max_changes / 2`
    /// violated rows and negative multipliers (each change mends at most one).
    fn dual_active_set(
        &mut self,
        qp: &StepQp,
        from: Solved,
        max_delta: f64,
        tolerance: f64,
        max_changes: usize,
        active: &mut Vec<bool>,
    ) -> Option<ActiveSetStep> {
        let (n, rows) = (self.n, self.rows);
        let Solved { mut set, mut d, mut z, mut delta, .. } = from;
        let scale = self.data_scale(qp);
        let a = qp.constraint_matrix();
        let mut changes = 0;
        // Each change mends at most one violated row or negative multiplier: a start with more
        // than half the budget of them seldom gets there (on `changes_4`, 29–175 of them and
        // every attempt failing after 30 changes; on the bench, most of those below 15 held).
        let dual_tol = dual_tolerance(tolerance, &z);
        let wrong = (0..rows)
            .filter(|&r| {
                if set[r] { !self.equality[r] && z[r] < -dual_tol } else { self.slack(qp, &d, r) < -tolerance * scale }
            })
            .count();
        if 2 * wrong > max_changes {
            return None;
        }
        let mut factorised = self.factorise(qp, &set, delta);
        'restart: loop {
            // The set's EQP at this δ, after a rise of δ.
            while !factorised {
                if delta >= max_delta {
                    return None;
                }
                delta = if delta == 0.0 { 1e-4 } else { (delta * 10.0).min(max_delta) };
                factorised = self.factorise(qp, &set, delta);
                if factorised {
                    (d, z) = self.set_step(qp, &set)?;
                }
            }
            // Dual feasibility: the most negative multiplier leaves, one at a time.
            loop {
                let tol = dual_tolerance(tolerance, &z);
                let leaving = (0..rows)
                    .filter(|&r| set[r] && !self.equality[r] && z[r] < -tol)
                    .min_by(|&i, &j| z[i].total_cmp(&z[j]));
                let Some(i) = leaving else { break };
                changes += 1;
                if changes > max_changes {
                    return None;
                }
                set[i] = false;
                factorised = self.factorise(qp, &set, delta);
                if !factorised {
                    continue 'restart;
                }
                (d, z) = self.set_step(qp, &set)?;
            }
            let mut joining: Option<(usize, f64)> = None;
            loop {
                let (r, t_r) = match joining {
                    Some(j) => j,
                    None => {
                        let pick = (0..rows)
                            .filter(|&r| !set[r] && self.slack(qp, &d, r) < -tolerance * scale)
                            .max_by(|&i, &j| self.violation(qp, &d, i).total_cmp(&self.violation(qp, &d, j)));
                        match pick {
                            Some(r) => (r, 0.0),
                            None => break 'restart,
                        }
                    }
                };
                changes += 1;
                if changes > max_changes {
                    return None;
                }
                // How d and the set's multipliers move per unit of the joining row's multiplier.
                let mut rhs = vec![0.0; n + rows];
                for &(c, k) in &self.by_row[r] {
                    rhs[c] -= a.nzval[k];
                }
                let direction = self.refined_solve(qp, &rhs, &set).ok()?;
                let (p, q) = direction.split_at(n);
                let ap: f64 = self.by_row[r].iter().map(|&(c, k)| a.nzval[k] * p[c]).sum();
                let row_size = self.row_size(qp, r);
                // −a_rᵀp is a_r's curvature-weighted norm on the set's null space: (near) zero
                // when the row depends on the set's rows.
                let t_full = if -ap > 1e-12 * (1.0 + row_size * row_size) {
                    (-self.slack(qp, &d, r)).max(0.0) / -ap
                } else {
                    f64::INFINITY
                };
                let leaving = (0..rows)
                    .filter(|&i| set[i] && !self.equality[i] && q[i] < 0.0)
                    .map(|i| (i, z[i].max(0.0) / -q[i]))
                    .min_by(|x, y| x.1.total_cmp(&y.1));
                let (t, leaves) = match leaving {
                    Some((i, t_dual)) if t_dual < t_full => (t_dual, Some(i)),
                    _ if t_full.is_finite() => (t_full, None),
                    // The row depends on the set's and no multiplier can make room: the QP's
                    // rows contradict.
                    _ => return None,
                };
                d.iter_mut().zip(p).for_each(|(x, p)| *x += t * p);
                (0..rows).filter(|&i| set[i]).for_each(|i| z[i] += t * q[i]);
                match leaves {
                    Some(i) => {
                        set[i] = false;
                        z[i] = 0.0;
                        joining = Some((r, t_r + t));
                    }
                    None => {
                        set[r] = true;
                        z[r] = t_r + t;
                        joining = None;
                    }
                }
                factorised = self.factorise(qp, &set, delta);
                if !factorised {
                    continue 'restart;
                }
            }
        }
        // The updates accumulate rounding: the set's EQP solved afresh is the step.
        let (d, z) = self.set_step(qp, &set)?;
        let held = self.holds(qp, &set, &d, &z, delta, tolerance);
        *active = set;
        held.then_some(ActiveSetStep { d, z, delta })
    }

    /// The EQP's step and QP duals on `set` with the system as last factorised.
    fn set_step(&mut self, qp: &StepQp, set: &[bool]) -> Option<(Vec<f64>, Vec<f64>)> {
        let rhs = self.eqp_rhs(qp, set);
        let solution = self.refined_solve(qp, &rhs, set).ok()?;
        let (d, z) = solution.split_at(self.n);
        Some((d.to_vec(), z.to_vec()))
    }

    /// The EQP's right-hand side on `set`: −q, and b on the set's rows.
    fn eqp_rhs(&self, qp: &StepQp, set: &[bool]) -> Vec<f64> {
        let n = self.n;
        let mut rhs = vec![0.0; n + self.rows];
        rhs[..n].iter_mut().zip(&qp.q[..n]).for_each(|(r, q)| *r = -q);
        for row in (0..self.rows).filter(|&r| set[r]) {
            rhs[n + row] = qp.b[row];
        }
        rhs
    }

    /// b − a·d of QP row `row`: negative where the step violates it.
    fn slack(&self, qp: &StepQp, d: &[f64], row: usize) -> f64 {
        let a = qp.constraint_matrix();
        qp.b[row] - self.by_row[row].iter().map(|&(c, k)| a.nzval[k] * d[c]).sum::<f64>()
    }

    /// 1 + the size of the QP's data (q and b), which the tolerances on steps and rows scale by.
    fn data_scale(&self, qp: &StepQp) -> f64 {
        1.0 + qp.q[..self.n].iter().chain(&qp.b[..self.rows]).fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// How far QP row `row` is violated by the step `d`, relative to the row's size.
    fn violation(&self, qp: &StepQp, d: &[f64], row: usize) -> f64 {
        -self.slack(qp, d, row) / self.row_size(qp, row).max(1e-12)
    }

    /// The largest coefficient of QP row `row`.
    fn row_size(&self, qp: &StepQp, row: usize) -> f64 {
        let a = qp.constraint_matrix();
        self.by_row[row].iter().fold(0.0f64, |size, &(_, k)| size.max(a.nzval[k].abs()))
    }

    /// The δ the next EQP's search starts from (a third of it): what a failed attempt would
    /// leave behind, to be put back with [`Self::restore`].
    pub fn history(&self) -> f64 {
        self.last_delta
    }

    /// Back to `last_delta`, and no factorisation for a border to extend: as before an attempt
    /// whose failure should leave no trace on the next solve.
    pub fn restore(&mut self, last_delta: f64) {
        self.last_delta = last_delta;
        self.update = None;
    }

    /// The per-variable scaling D of the shift δ·D the last system was filled with.
    pub fn shift_scale(&self) -> &[f64] {
        &self.shift_scale
    }

    /// The EQP's step on `active` at `delta`, whether or not it is the QP's solution: a
    /// second-order correction, on the set and shift of the step it corrects (whose
    /// factorisation, border included, serves again: only the right-hand side changed).
    pub fn solve_on(&mut self, qp: &StepQp, active: &[bool], delta: f64) -> Option<Vec<f64>> {
        self.equality_step(qp, active, delta, delta).map(|(d, _, _)| d)
    }

    /// The EQP's step and QP duals on `active` (zero off it), with the δ that made the system
    /// quasi-definite and the system without δ_c solved. `None` also when the set holds rows
    /// the step cannot meet together (more rows than the step has freedom, or rows that
    /// contradict), which no δ mends: δ is raised only while it brings the residual down.
    fn equality_step(
        &mut self,
        qp: &StepQp,
        active: &[bool],
        delta: f64,
        max_delta: f64,
    ) -> Option<(Vec<f64>, Vec<f64>, f64)> {
        let n = self.n;
        // Both sides of a row: in contradiction (a side's bounds that meet make an equality).
        self.system_set(active)?;
        // δ from a third of the last one that was needed (IPOPT's κ_w⁻) when that is more,
        // raised from 1e-4 ×10.
        let mut delta = delta.max(self.last_delta / 3.0).min(max_delta);
        let mut last_residual = f64::INFINITY;
        let solution = loop {
            if self.factorise(qp, active, delta) {
                let rhs = self.eqp_rhs(qp, active);
                // A quasi-definite system can still be too ill-conditioned for LDLᵀ without
                // pivoting: then it counts as failed, and δ goes up while that helps.
                let residual = match self.refined_solve(qp, &rhs, active) {
                    Ok(solution) => break solution,
                    Err(residual) => residual,
                };
                if residual.is_finite() && residual > 0.5 * last_residual {
                    return None;
                }
                last_residual = residual;
            }
            if delta < max_delta {
                delta = if delta == 0.0 { 1e-4 } else { delta * 10.0 };
            } else {
                return None;
            }
        };
        self.last_delta = delta;
        // Refined against the system without δ_c, y is the QP's multiplier (zero off W).
        let (d, z) = solution.split_at(n);
        Some((d.to_vec(), z.to_vec(), delta))
    }

    /// Whether `d`, `y` solve the QP (with H + δD): stationarity and the active rows
    /// within `tolerance` (relative to the data's size), the inactive rows satisfied, the
    /// active inequalities' multipliers not negative.
    fn holds(&self, qp: &StepQp, active: &[bool], d: &[f64], y: &[f64], delta: f64, tolerance: f64) -> bool {
        let a = qp.constraint_matrix();
        let hess = qp.hessian_values();
        let scale = self.data_scale(qp);
        let mut stationarity: Vec<f64> = qp.q[..self.n].to_vec();
        for (j, s) in stationarity.iter_mut().enumerate() {
            *s += delta * self.shift_scale[j] * d[j];
        }
        for (k, &(r, c)) in self.hessian_pattern.iter().enumerate() {
            stationarity[r] += hess[k] * d[c];
            if r != c {
                stationarity[c] += hess[k] * d[r];
            }
        }
        let dual_tolerance = dual_tolerance(tolerance, y);
        for row in 0..self.rows {
            let slack = self.slack(qp, d, row);
            if active[row] {
                if slack.abs() > tolerance * scale || (!self.equality[row] && y[row] < -dual_tolerance) {
                    return false;
                }
                for &(c, k) in &self.by_row[row] {
                    stationarity[c] += a.nzval[k] * y[row];
                }
            } else if slack < -tolerance * scale {
                return false;
            }
        }
        stationarity.iter().all(|s| s.abs() <= tolerance * scale)
    }

    /// Fills the values for the active set and δ and factorises: whether the system is
    /// quasi-definite (n positive pivots, the rest negative).
    fn factorise(&mut self, qp: &StepQp, active: &[bool], delta: f64) -> bool {
        let Some(active) = self.system_set(active) else { return false };
        let active = active.as_slice();
        let a = qp.constraint_matrix();
        let hess = qp.hessian_values();
        if let Some(update) = &self.update
            && update.delta == delta
            && update.hessian == hess
            && update.constraints == a.nzval
        {
            // The values hold `filled` at these data: only the rows that differ change.
            let regularisation = self.row_regularisation;
            let values = &mut self.system.matrix.nzval;
            for row in (0..self.system_rows).filter(|&r| self.filled[r] != active[r]) {
                for &(at, k) in &self.row_values[row] {
                    // Summed onto zero as the full fill does (A's −0.0 becomes 0.0).
                    values[at] = 0.0 + row_entry(active[row], a.nzval[k]);
                }
                values[self.row_diagonal[row]] = row_diagonal_value(active[row], regularisation);
            }
            self.filled.copy_from_slice(active);
            let changed: Vec<usize> = (0..self.system_rows).filter(|&r| active[r] != update.base[r]).collect();
            let joining: Vec<usize> =
                changed.iter().copied().filter(|&r| !update.rows.iter().any(|&(b, _)| b == r)).collect();
            if changed.len() <= SCHUR_ROWS
                && joining.len() <= NEW_COLUMNS
                && let Some(quasi_definite) = self.bordered(qp, active, &joining)
            {
                return quasi_definite;
            }
            return self.factorise_afresh(qp, active, delta);
        }
        self.filled.copy_from_slice(active);
        for (scale, diagonal) in self.shift_scale.iter_mut().zip(&self.hessian_diagonal) {
            *scale = diagonal.map_or(1.0, |k| hess[k].abs().max(SHIFT_SCALE_FLOOR) / SHIFT_SCALE_FLOOR);
        }
        let regularisation = self.row_regularisation;
        let values = &mut self.system.matrix.nzval;
        values.iter_mut().for_each(|v| *v = 0.0);
        for &(at, entry) in &self.system.sources {
            values[at] += match entry {
                Entry::Hessian(k) => hess[k],
                Entry::PrimalDiagonal(j) => delta * self.shift_scale[j],
                Entry::Row(row, k) => row_entry(active[row], a.nzval[k]),
                Entry::RowDiagonal(row) => row_diagonal_value(active[row], regularisation),
            };
        }
        self.factorise_afresh(qp, active, delta)
    }

    /// Factorises the values the matrix holds for the system rows `active` at `delta`, which
    /// become the base of the border when the system is quasi-definite: whether it is.
    fn factorise_afresh(&mut self, qp: &StepQp, active: &[bool], delta: f64) -> bool {
        let quasi_definite = self.system.factorise() == Some(self.n);
        self.update = quasi_definite
            .then(|| SchurUpdate::fresh(active, delta, qp.hessian_values(), &qp.constraint_matrix().nzval));
        quasi_definite
    }

    /// The factorised system bordered by the rows where `active` differs from its base, the
    /// border's rows kept and `joining` (changed rows not yet in it) added: whether the system
    /// on `active` is quasi-definite, `None` when S has a pivot too small to trust (then the
    /// system is factorised afresh).
    fn bordered(&mut self, qp: &StepQp, active: &[bool], joining: &[usize]) -> Option<bool> {
        let (n, dim) = (self.n, self.n + self.system_rows);
        let a = qp.constraint_matrix();
        let mut update = self.update.take()?;
        // Rows back in their base state leave the border; newly changed rows join it.
        let rows = std::mem::take(&mut update.rows);
        let entries = std::mem::take(&mut update.entries);
        let columns = std::mem::take(&mut update.columns);
        for (((row, joins), entries), column) in rows.into_iter().zip(entries).zip(columns) {
            if active[row] != update.base[row] {
                update.rows.push((row, joins));
                update.entries.push(entries);
                update.columns.push(column);
            }
        }
        for &row in joining {
            let joins = active[row];
            let mut column = vec![0.0; dim];
            let entries: Vec<(usize, f64)> = if joins {
                self.system_by_row[row].iter().map(|&(c, k)| (c, a.nzval[k])).collect()
            } else {
                column[n + row] = 1.0;
                Vec::new()
            };
            entries.iter().for_each(|&(c, v)| column[c] = v);
            self.system.factor.solve(&mut column);
            update.rows.push((row, joins));
            update.entries.push(entries);
            update.columns.push(column);
        }
        // S = D − Vᵀ K_B⁻¹ V and its LDLᵀ.
        let k = update.rows.len();
        let mut schur = vec![0.0; k * k];
        for (i, (&(row, joins), entries)) in update.rows.iter().zip(&update.entries).enumerate() {
            for j in 0..=i {
                let column = &update.columns[j];
                let vtu =
                    if joins { entries.iter().map(|&(c, v)| v * column[c]).sum::<f64>() } else { column[n + row] };
                let diagonal = if i == j && joins { -self.row_regularisation } else { 0.0 };
                schur[i * k + j] = diagonal - vtu;
            }
        }
        let size = (0..k).fold(1.0f64, |m, i| m.max(schur[i * k + i].abs()));
        let (mut l, mut d) = (vec![0.0; k * k], vec![0.0; k]);
        for i in 0..k {
            for j in 0..i {
                let sum: f64 = (0..j).map(|p| l[i * k + p] * l[j * k + p] * d[p]).sum();
                l[i * k + j] = (schur[i * k + j] - sum) / d[j];
            }
            d[i] = schur[i * k + i] - (0..i).map(|p| l[i * k + p] * l[i * k + p] * d[p]).sum::<f64>();
            if !d[i].is_finite() || d[i].abs() <= 1e-12 * size {
                return None;
            }
        }
        let positive = d.iter().filter(|v| **v > 0.0).count();
        let leaving = update.rows.iter().filter(|(_, joins)| !joins).count();
        (update.l, update.d) = (l, d);
        self.update = Some(update);
        // The base was quasi-definite (n positive pivots): so is this system when S's positive
        // pivots are the leaving rows'.
        Some(positive == leaving)
    }

    /// x ← K⁻¹ x for the system on the current set: the factor's solve, through the border of
    /// the rows changed since it was factorised.
    fn apply_inverse(&mut self, x: &mut [f64]) {
        let Some(update) = self.update.as_ref().filter(|u| !u.rows.is_empty()) else {
            self.system.factor.solve(x);
            return;
        };
        let (n, k) = (self.n, update.rows.len());
        let rhs: Vec<f64> = update.rows.iter().map(|&(row, _)| x[n + row]).collect();
        update.rows.iter().for_each(|&(row, _)| x[n + row] = 0.0);
        self.system.factor.solve(x);
        // w = S⁻¹ (s − Vᵀ z), s the joining rows' right-hand sides.
        let mut w: Vec<f64> = update
            .rows
            .iter()
            .zip(&update.entries)
            .zip(&rhs)
            .map(
                |((&(row, joins), entries), &r)| {
                    if joins { r - entries.iter().map(|&(c, v)| v * x[c]).sum::<f64>() } else { -x[n + row] }
                },
            )
            .collect();
        for i in 0..k {
            w[i] -= (0..i).map(|p| update.l[i * k + p] * w[p]).sum::<f64>();
        }
        w.iter_mut().zip(&update.d).for_each(|(w, d)| *w /= d);
        for i in (0..k).rev() {
            w[i] -= (i + 1..k).map(|p| update.l[p * k + i] * w[p]).sum::<f64>();
        }
        for (column, wi) in update.columns.iter().zip(&w) {
            x.iter_mut().zip(column).for_each(|(x, c)| *x -= c * wi);
        }
        for ((&(row, joins), wi), r) in update.rows.iter().zip(&w).zip(&rhs) {
            x[n + row] = if joins { *wi } else { -r };
        }
    }

    /// The solution of the system as factorised for `rhs`, refined against the system without
    /// the rows' regularisation δ_c (as Clarabel and OSQP refine their regularised systems),
    /// when the refinement brings the residual down to 1e-10 of the data, else the residual
    /// left (infinite when it is not finite).
    fn refined_solve(&mut self, qp: &StepQp, rhs: &[f64], active: &[bool]) -> Result<Vec<f64>, f64> {
        let set = self.system_set(active).ok_or(f64::INFINITY)?;
        let rhs = self.over_system_rows(rhs, active);
        let mut solved = self.refined_solve_once(&rhs, &set);
        // A border can lose the accuracy the factorisation of the set itself has.
        if let Some(update) = self.update.as_ref().filter(|u| !u.rows.is_empty())
            && solved.is_err()
            && self.factorise_afresh(qp, &set, update.delta)
        {
            solved = self.refined_solve_once(&rhs, &set);
        }
        solved.map(|solution| self.over_qp_rows(&solution, active))
    }

    /// The system rows `active` holds; `None` when it holds both sides of one.
    fn system_set(&self, active: &[bool]) -> Option<Vec<bool>> {
        let mut set = vec![false; self.system_rows];
        for row in (0..self.rows).filter(|&r| active[r]) {
            let at = self.system_row[row];
            if set[at] {
                return None;
            }
            set[at] = true;
        }
        Some(set)
    }

    /// A vector over the variables and the QP rows `active` holds, over the system's rows.
    fn over_system_rows(&self, x: &[f64], active: &[bool]) -> Vec<f64> {
        let n = self.n;
        let mut y = vec![0.0; n + self.system_rows];
        y[..n].copy_from_slice(&x[..n]);
        for row in (0..self.rows).filter(|&r| active[r]) {
            y[n + self.system_row[row]] = self.system_sign[row] * x[n + row];
        }
        y
    }

    /// The system's solution over the variables and the QP rows (zero off `active`).
    fn over_qp_rows(&self, y: &[f64], active: &[bool]) -> Vec<f64> {
        let n = self.n;
        let mut x = vec![0.0; n + self.rows];
        x[..n].copy_from_slice(&y[..n]);
        for row in (0..self.rows).filter(|&r| active[r]) {
            x[n + row] = self.system_sign[row] * y[n + self.system_row[row]];
        }
        x
    }

    /// One solve through the factorisation (and its border), over the system rows (`active`
    /// those held), refined to 1e-12 of the data, or
    /// to 1e-10 where the refinement stops; else the residual left. Refinement converges
    /// geometrically or not at all: it stops where the rate of its last step cannot reach
    /// 1e-10 in the steps left (a fifth of the bench's solves went to refinements that ran all
    /// ten steps and failed).
    fn refined_solve_once(&mut self, rhs: &[f64], active: &[bool]) -> Result<Vec<f64>, f64> {
        let mut solution = rhs.to_vec();
        self.apply_inverse(&mut solution);
        let size = 1.0 + rhs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (target, accepted) = (1e-12 * size, 1e-10 * size);
        let (mut last, mut step) = (f64::INFINITY, 0);
        loop {
            let mut correction = self.residual(&solution, rhs, active);
            let worst = correction.iter().fold(0.0f64, |m, r| m.max(r.abs()));
            if worst <= target {
                return Ok(solution);
            }
            let rate = (worst / last).min(1.0);
            let reachable = worst * rate.powi((REFINEMENTS - step) as i32) <= accepted;
            if step == REFINEMENTS || !reachable {
                return if worst <= accepted {
                    Ok(solution)
                } else {
                    Err(if worst.is_finite() { worst } else { f64::INFINITY })
                };
            }
            (last, step) = (worst, step + 1);
            self.apply_inverse(&mut correction);
            solution.iter_mut().zip(&correction).for_each(|(s, c)| *s += c);
        }
    }

    /// rhs − K·solution, with K the symmetric matrix from its upper triangle, without the
    /// regularisation δ_c of the active rows.
    fn residual(&self, solution: &[f64], rhs: &[f64], active: &[bool]) -> Vec<f64> {
        let mut r = rhs.to_vec();
        let m = &self.system.matrix;
        for col in 0..m.n {
            let (start, end) = (m.colptr[col], m.colptr[col + 1]);
            let (rows, values) = (&m.rowval[start..end], &m.nzval[start..end]);
            let x = solution[col];
            // A sorted column of the upper triangle ends with its diagonal, when it has one.
            let (rows, values, diagonal) = match rows.split_last() {
                Some((&last, rest)) if last == col => (rest, &values[..rest.len()], values[rest.len()]),
                _ => (rows, values, 0.0),
            };
            let mut from_column = diagonal * x;
            // An inactive row's column holds zeros but for its diagonal.
            if col < self.n || active[col - self.n] {
                for (&row, &v) in rows.iter().zip(values) {
                    r[row] -= v * x;
                    from_column += v * solution[row];
                }
            }
            r[col] -= from_column;
        }
        // K holds −δ_c on the active rows' diagonal; the system refined against has none.
        for (row, _) in active.iter().enumerate().filter(|(_, a)| **a) {
            r[self.n + row] -= self.row_regularisation * solution[self.n + row];
        }
        r
    }
}

/// A QP row's diagonal in the system: −δ_c when active, −1 (its multiplier zero) when not.
fn row_diagonal_value(active: bool, regularisation: f64) -> f64 {
    if active { -regularisation } else { -1.0 }
}

/// A QP row's entry of A in the system: in it when the row is active, zero when not.
fn row_entry(active: bool, value: f64) -> f64 {
    if active { value } else { 0.0 }
}

/// The tolerance on multipliers `z`: `tolerance` relative to their size.
fn dual_tolerance(tolerance: f64, z: &[f64]) -> f64 {
    tolerance * (1.0 + z.iter().fold(0.0f64, |m, v| m.max(v.abs())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ProblemBuilder;
    use crate::residual;

    residual!(Distance, |x| [(x[0] - 30.0) * (x[0] - 30.0) * 0.5]);
    residual!(linear Twice, |x| [x[0] * 2.0]);
    residual!(linear Position, |x| [x[0]]);

    /// min ½d² − 30d s.t. d ≤ 30 + 2e-8: the row's EQP multiplier is −2e-8, within the margin
    /// by which `identify` keeps a row (1e-9 of data of size 30) but beyond the sign test of
    /// `holds` (1e-9). The row has to leave, and the EQP without it is the QP's solution.
    #[test]
    fn a_weakly_active_row_with_a_negative_multiplier_leaves_the_set() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[f64::NEG_INFINITY], &[f64::INFINITY], &[0.0]);
        b.add_cost("distance", &[x.at(0)], Distance);
        b.add_constraint("position", &[x.at(0)], &[f64::NEG_INFINITY], &[30.0 + 2e-8], Position);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        qp.hessian_mut().iter_mut().for_each(|h| *h = 1.0);
        qp.set_jacobian(&[1.0]);
        qp.set_point(&problem, &[-30.0], &[0.0], &[0.0], 0.0);
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        let mut active = vec![true];
        let step = kkt.solve(&qp, &mut active, 0.0, 1e4, 1e-9, 8).expect("the EQP without the row holds");
        assert_eq!(active, vec![false]);
        assert!((step.d[0] - 30.0).abs() < 1e-9, "{:?}", step.d);
        assert!(step.z.iter().all(|z| *z == 0.0), "{:?}", step.z);
    }

    residual!(linear Sum, |x| [x[0] + x[1]]);

    /// The QP min ½‖d − 30‖² over two variables s.t. d₀ ≤ 1, d₀ + d₁ ≤ 3, d₁ ≤ 10 and d₀ ≥ 0
    /// (the problem, and its step QP at d = 0 with H = I): its solution is d = (1, 2).
    fn two_variables_four_rows() -> (Problem, StepQp) {
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[f64::NEG_INFINITY; 2], &[f64::INFINITY; 2], &[0.0; 2]);
        b.add_cost("distance0", &[x.at(0)], Distance);
        b.add_cost("distance1", &[x.at(1)], Distance);
        b.add_constraint("once", &[x.at(0)], &[f64::NEG_INFINITY], &[1.0], Position);
        b.add_constraint("sum", &[x.at(0), x.at(1)], &[f64::NEG_INFINITY], &[3.0], Sum);
        b.add_constraint("cap", &[x.at(1)], &[f64::NEG_INFINITY], &[10.0], Position);
        b.add_constraint("floor", &[x.at(0)], &[0.0], &[f64::INFINITY], Position);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        qp.hessian_mut().iter_mut().for_each(|h| *h = 1.0);
        qp.set_jacobian(&[1.0; 5]);
        qp.set_point(&problem, &[-30.0, -30.0], &[0.0; 4], &[0.0; 2], 0.0);
        (problem, qp)
    }

    /// That QP from the set {d₀ ≥ 0} with one primal-dual set allowed, so that the dual
    /// active-set method does the work: d₀ ≥ 0 has a negative multiplier and leaves; then the
    /// rows join, most violated first, multipliers kept non-negative, until the solution
    /// d = (1, 2) with multipliers 1 and 28 on the first two rows.
    #[test]
    fn the_dual_active_set_method_finds_the_solution_the_primal_dual_loop_did_not_reach() {
        let (problem, qp) = two_variables_four_rows();
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        let mut active = vec![false, false, false, true];
        let step = kkt.solve(&qp, &mut active, 0.0, 1e4, 1e-9, 1).expect("the dual method reaches the solution");
        assert_eq!(active, vec![true, true, false, false]);
        assert!((step.d[0] - 1.0).abs() < 1e-9 && (step.d[1] - 2.0).abs() < 1e-9, "{:?}", step.d);
        let expected = [1.0, 28.0, 0.0, 0.0];
        assert!(step.z.iter().zip(expected).all(|(z, e)| (z - e).abs() < 1e-6), "{:?}", step.z);
        // With a budget smaller than twice the start's violated rows and negative multipliers
        // (three), no attempt and no step: the caller goes to Clarabel.
        let mut active = vec![false, false, false, true];
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        let first = kkt.equality_step(&qp, &active, 0.0, 1e4).expect("the first set solves");
        let from = Solved { set: active.clone(), d: first.0, z: first.1, delta: first.2, tried: Vec::new() };
        assert!(kkt.dual_active_set(&qp, from, 1e4, 1e-9, 2, &mut active).is_none());
    }

    /// Clarabel's tolerance changed in place between solves of that QP (the SQP's forcing
    /// term): a looser one stops sooner, the solver is not built again, and the tight one set
    /// back solves as at first.
    #[test]
    fn the_qp_tolerance_changes_in_place() {
        let (_, mut qp) = two_variables_four_rows();
        qp.compose(0.0, 0.0, &[1.0; 5], &[], &[]);
        let tight = qp.solve().expect("tight");
        qp.set_tolerance(1e-2).expect("loose");
        let loose = qp.solve().expect("loose");
        qp.set_tolerance(1e-10).expect("tight again");
        let again = qp.solve().expect("tight again");
        assert!(loose.iterations < tight.iterations, "{} against {}", loose.iterations, tight.iterations);
        assert_eq!(again.iterations, tight.iterations);
        assert!((tight.x[0] - 1.0).abs() < 1e-8 && (tight.x[1] - 2.0).abs() < 1e-8, "{:?}", tight.x);
        assert_eq!(again.x, tight.x);
        assert_eq!(qp.builds, 1);
    }

    /// min ½d² + g·d on one variable with −1 ≤ d ≤ 2 as a two-sided row and −5 ≤ d ≤ 5 as
    /// its bounds: four QP rows, two system rows (each pair shares one). With g = −30 the
    /// loop ends on the upper side (d = 2, multiplier 28); with g = 30 on the lower side, the
    /// same system row with its right-hand side and multiplier negated (d = −1, multiplier
    /// 29); both sides of the row at once are refused.
    #[test]
    fn the_two_sides_of_a_row_share_one_system_row() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[-5.0], &[5.0], &[0.0]);
        b.add_cost("distance", &[x.at(0)], Distance);
        b.add_constraint("position", &[x.at(0)], &[-1.0], &[2.0], Position);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        qp.hessian_mut().iter_mut().for_each(|h| *h = 1.0);
        qp.set_jacobian(&[1.0]);
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        assert_eq!((kkt.rows, kkt.system_rows), (4, 2));
        // The QP rows: the row's upper and lower sides, then the variable's.
        for (g, d, multipliers) in [(-30.0, 2.0, [28.0, 0.0]), (30.0, -1.0, [0.0, 29.0])] {
            qp.set_point(&problem, &[g], &[0.0], &[0.0], 0.0);
            let mut active = vec![false; 4];
            let step = kkt.solve(&qp, &mut active, 0.0, 1e4, 1e-9, 8).expect("the loop ends on one side");
            assert!((step.d[0] - d).abs() < 1e-9, "g = {g}: {:?}", step.d);
            assert!(
                (step.z[0] - multipliers[0]).abs() < 1e-9 && (step.z[1] - multipliers[1]).abs() < 1e-9,
                "{:?}",
                step.z
            );
            assert_eq!(active, vec![multipliers[0] > 0.0, multipliers[1] > 0.0, false, false]);
        }
        assert!(kkt.equality_step(&qp, &[true, true, false, false], 0.0, 1e4).is_none());
    }

    residual!(Bowl, |x| [x[0] * x[0] + x[1] * x[1]]);

    /// H = diag(−50, 2), g = (1, 1), one inactive row: the shift is δ·D with Marquardt's
    /// D = diag(|H_jj| / SHIFT_SCALE_FLOOR), so the first δ of the ladder (1e-4 ×10) that
    /// makes the system quasi-definite is 0.1, where the first variable's shift is 50 / 0.3,
    /// and the second variable's step is −1/(2 + 2 / 0.3), not the −1/(2 + 100) of a uniform
    /// shift large enough for the first.
    #[test]
    fn the_shift_is_scaled_by_each_variables_curvature() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[f64::NEG_INFINITY; 2], &[f64::INFINITY; 2], &[0.0; 2]);
        b.add_cost("bowl", &[x.at(0), x.at(1)], Bowl);
        b.add_constraint("x0", &[x.at(0)], &[f64::NEG_INFINITY], &[1e3], Position);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        for (k, (&r, &c)) in problem.hess_rows.iter().zip(&problem.hess_cols).enumerate() {
            qp.hessian_mut()[k] = match (r, c) {
                (0, 0) => -50.0,
                (1, 1) => 2.0,
                _ => 0.0,
            };
        }
        qp.set_jacobian(&[1.0]);
        qp.set_point(&problem, &[1.0, 1.0], &[0.0], &[0.0; 2], 0.0);
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        let mut active = vec![false];
        let step = kkt.solve(&qp, &mut active, 0.0, 1e4, 1e-9, 8).expect("the unconstrained step holds");
        assert!((step.delta - 0.1).abs() < 1e-12, "δ = {}", step.delta);
        let scale = [50.0 / SHIFT_SCALE_FLOOR, 2.0 / SHIFT_SCALE_FLOOR];
        assert_eq!(kkt.shift_scale(), &scale);
        assert!((step.d[0] + 1.0 / (-50.0 + 0.1 * scale[0])).abs() < 1e-12, "{:?}", step.d);
        assert!((step.d[1] + 1.0 / (2.0 + 0.1 * scale[1])).abs() < 1e-12, "{:?}", step.d);
    }

    residual!(Pair, |x| [(x[0] - 1.0) * (x[1] + 2.0)]);

    /// A set that differs from the factorised one by rows joining and leaving borders the
    /// factorisation: on a QP of three variables and five rows, with H = [2 .5 0; .5 −1 .3;
    /// 0 .3 2], each set reached from the base {x₁ ≤ 1, x₂ ≥ 0} gives the solve and the verdict
    /// on quasi-definiteness of that set factorised afresh — including x₁'s row leaving, which
    /// takes away the curvature the set needs (H on (x₀, x₁) is indefinite).
    #[test]
    fn a_bordered_factorisation_solves_as_the_set_factorised_afresh() {
        let (free, none) = ([f64::NEG_INFINITY], [f64::INFINITY]);
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[f64::NEG_INFINITY; 3], &[f64::INFINITY; 3], &[0.0; 3]);
        b.add_cost("pair01", &[x.at(0), x.at(1)], Pair);
        b.add_cost("pair12", &[x.at(1), x.at(2)], Pair);
        b.add_constraint("x0", &[x.at(0)], &free, &[1.0], Position);
        b.add_constraint("x1", &[x.at(1)], &free, &[1.0], Position);
        b.add_constraint("sum01", &[x.at(0), x.at(1)], &free, &[1.0], Sum);
        b.add_constraint("x2", &[x.at(2)], &[0.0], &none, Position);
        b.add_constraint("sum12", &[x.at(1), x.at(2)], &free, &[2.0], Sum);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        // Each position's value once (the two costs share x₁'s diagonal).
        let mut seen = Vec::new();
        for (k, (&r, &c)) in problem.hess_rows.iter().zip(&problem.hess_cols).enumerate() {
            let at = (r.min(c), r.max(c));
            let value = match at {
                (0, 0) | (2, 2) => 2.0,
                (1, 1) => -1.0,
                (0, 1) => 0.5,
                (1, 2) => 0.3,
                _ => 0.0,
            };
            qp.hessian_mut()[k] = if seen.contains(&at) { 0.0 } else { value };
            seen.push(at);
        }
        qp.set_jacobian(&[1.0; 7]);
        qp.set_point(&problem, &[-1.0, 2.0, -3.0], &[0.0; 5], &[0.0; 3], 0.0);
        // The QP rows: the four upper bounds (x0, x1, sum01, sum12), then x2's lower one.
        let base = vec![false, true, false, false, true];
        let sets = [
            (vec![false, true, true, false, true], true),
            (vec![true, true, false, false, false], true),
            (vec![false, false, false, false, true], false),
            (vec![false, false, false, true, true], true),
        ];
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        for (set, quasi_definite) in sets {
            assert!(kkt.factorise(&qp, &base, 0.0), "the base is quasi-definite");
            assert_eq!(kkt.factorise(&qp, &set, 0.0), quasi_definite, "{set:?} through the border");
            // The values changed row by row for the border are those of the set filled afresh.
            let bordered_values = kkt.system.matrix.nzval.clone();
            let changed = set.iter().zip(&base).filter(|(a, b)| a != b).count();
            assert_eq!(kkt.update.as_ref().map(|u| u.rows.len()), Some(changed), "{set:?} bordered");
            let mut fresh = ActiveSetKkt::new(&problem, &qp).expect("system");
            assert_eq!(fresh.factorise(&qp, &set, 0.0), quasi_definite, "{set:?} factorised");
            assert_eq!(bordered_values, fresh.system.matrix.nzval, "{set:?}: the values");
            if quasi_definite {
                let worst = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                // One solve each: the same to the accuracy of LDLᵀ on a system whose rows are
                // regularised by δ_c = 1e-8 (about 1e-8 here); a wrong border is off by O(1).
                let rhs = kkt.eqp_rhs(&qp, &set);
                let (mut bordered, mut factorised) = (rhs.clone(), rhs.clone());
                kkt.apply_inverse(&mut bordered);
                fresh.apply_inverse(&mut factorised);
                assert!(worst(&bordered, &factorised) < 1e-6, "{set:?}: {bordered:?} against {factorised:?}");
                // Refined against the system without δ_c: the same solution.
                let bordered = kkt.refined_solve_once(&rhs, &set).expect("refined through the border");
                let factorised = fresh.refined_solve_once(&rhs, &set).expect("refined");
                assert!(worst(&bordered, &factorised) < 1e-10, "{set:?}: {bordered:?} against {factorised:?}");
            }
        }
    }

    /// min ½d² − 30d s.t. d ≤ 1 and 2d ≤ 2.5: from the empty set both rows are violated and
    /// join, but together they ask for d = 1 and d = 1.25, which no step meets. The loop goes
    /// back to the empty set's solution and adds the more violated row alone (d ≤ 1: 29
    /// against 28.75 per unit of the row), which is the QP's solution.
    #[test]
    fn a_set_the_step_cannot_meet_is_built_up_one_row_at_a_time() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[f64::NEG_INFINITY], &[f64::INFINITY], &[0.0]);
        b.add_cost("distance", &[x.at(0)], Distance);
        b.add_constraint("once", &[x.at(0)], &[f64::NEG_INFINITY], &[1.0], Position);
        b.add_constraint("twice", &[x.at(0)], &[f64::NEG_INFINITY], &[2.5], Twice);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        qp.hessian_mut().iter_mut().for_each(|h| *h = 1.0);
        qp.set_jacobian(&[1.0, 2.0]);
        qp.set_point(&problem, &[-30.0], &[0.0, 0.0], &[0.0], 0.0);
        let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
        let mut active = vec![false, false];
        let step = kkt.solve(&qp, &mut active, 0.0, 1e4, 1e-9, 8).expect("the set with d ≤ 1 alone holds");
        assert_eq!(active, vec![true, false]);
        assert!((step.d[0] - 1.0).abs() < 1e-9, "{:?}", step.d);
        assert!((step.z[0] - 29.0).abs() < 1e-6 && step.z[1] == 0.0, "{:?}", step.z);
    }

    /// min ½d² − 30d s.t. d = 1, factorised with a row regularisation δ_c and refined against
    /// the system without it: each refinement step shrinks the error by δ_c / (1 + δ_c) here.
    /// At δ_c = 0.02 (a rate of 0.02) it reaches the target, and is not cut short by the test
    /// that stops a refinement that cannot; at δ_c = 1 (0.5 per step, 1e-3 in ten steps) it
    /// cannot reach 1e-10 and ends with the residual left.
    #[test]
    fn refinement_goes_on_while_it_can_reach_the_target_and_stops_where_it_cannot() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variables("x", &[f64::NEG_INFINITY], &[f64::INFINITY], &[0.0]);
        b.add_cost("distance", &[x.at(0)], Distance);
        b.add_constraint("position", &[x.at(0)], &[1.0], &[1.0], Position);
        let problem = b.build().expect("problem");
        let mut qp = StepQp::new(&problem, false, None, 1e-10, 200, false).expect("QP");
        qp.hessian_mut().iter_mut().for_each(|h| *h = 1.0);
        qp.set_jacobian(&[1.0]);
        qp.set_point(&problem, &[-30.0], &[0.0], &[0.0], 0.0);
        let active = vec![true];
        let solve = |regularisation: f64| {
            let mut kkt = ActiveSetKkt::new(&problem, &qp).expect("system");
            kkt.row_regularisation = regularisation;
            assert!(kkt.factorise(&qp, &active, 0.0), "quasi-definite");
            let rhs = kkt.eqp_rhs(&qp, &active);
            kkt.refined_solve_once(&rhs, &active)
        };
        // d = 1 and the multiplier of the row y = 29 (d − 30 + y = 0).
        let refined = solve(0.02).expect("refined to the target");
        assert!((refined[0] - 1.0).abs() < 1e-12 && (refined[1] - 29.0).abs() < 1e-11, "{refined:?}");
        let left = solve(1.0).expect_err("0.5 per step does not reach 1e-10 in ten steps");
        assert!(left > 1e-10 * 31.0 && left.is_finite(), "{left}");
    }
}

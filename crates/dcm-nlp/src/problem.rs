//! The NLP description: variable sets, constraint blocks and cost terms, each a small residual
//! on a few variables, assembled into one sparse problem (in the manner of ifopt).
//!
//! ```text
//! minimise   Σ_cost-terms f_t(x_t)
//! subject to c_lower ≤ c(x) ≤ c_upper      (rows of the constraint blocks; equal bounds = equality)
//!            x_lower ≤ x ≤ x_upper
//! ```
//!
//! A block implements [`Residual`] once, generically over [`Scalar`]; first derivatives come
//! from one pass per local variable with dual numbers, second derivatives from one pass per
//! pair of local variables with hyper-dual numbers. Sparsity patterns (the Jacobian's rows ×
//! local variables, the Hessian's upper triangle of each block's local variables) are fixed
//! when the problem is built.

use std::collections::BTreeMap;

use num_dual::{Dual64, HyperDual64};

use crate::scalar::Scalar;

/// A residual on a few local variables: `out = r(x)`, written once for every scalar type.
pub trait Residual: Send + Sync {
    /// Evaluates the residual. `x` holds the block's local variables in the order they were
    /// given; `out` has one slot per row and arrives zeroed.
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]);

    /// Whether the residual is affine in `x` (its Hessian is zero and is never evaluated).
    fn is_linear(&self) -> bool {
        false
    }

    /// The pairs `(a, b)` of local variables whose second derivative may be non-zero (either
    /// order; include `(a, a)` for diagonal terms). `None`: every pair. Declaring them keeps
    /// the Hessian sparse and saves a hyper-dual pass for every pair left out.
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        None
    }
}

/// Where a variable set sits in the problem's vector of unknowns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VarRange {
    /// Index of the set's first variable.
    pub start: usize,
    /// Number of variables.
    pub len: usize,
}

impl VarRange {
    /// Global index of the set's `i`-th variable.
    pub fn at(&self, i: usize) -> usize {
        debug_assert!(i < self.len);
        self.start + i
    }

    /// Global indices of all the set's variables.
    pub fn indices(&self) -> Vec<usize> {
        (self.start..self.start + self.len).collect()
    }
}

/// Why a problem could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ProblemError {
    /// A bound or initial value is NaN, or a lower bound exceeds its upper bound.
    #[error("{what} `{name}`, entry {index}: {problem}")]
    BadBound {
        /// "variable set" or "constraint".
        what: &'static str,
        /// Name of the set or block.
        name: String,
        /// Entry within it.
        index: usize,
        /// What is wrong.
        problem: String,
    },
    /// A block refers to a variable that does not exist, or to one twice.
    #[error("block `{name}`: {problem}")]
    BadBlock {
        /// The block.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// No variables.
    #[error("the problem has no variables")]
    Empty,
}

/// One block, object-safe: the problem holds them boxed.
pub(crate) trait Block: Send + Sync {
    fn name(&self) -> &str;
    fn rows(&self) -> usize;
    fn vars(&self) -> &[usize];
    fn is_linear(&self) -> bool;
    /// Values at local `x`.
    fn value(&self, x: &[f64], out: &mut [f64]);
    /// Values and the dense row-major `rows × vars` Jacobian.
    fn jacobian(&self, x: &[f64], out: &mut [f64], jac: &mut [f64]);
    /// Local indices of the variables that appear in the Hessian, sorted.
    fn hessian_vars(&self) -> &[usize];
    /// The declared pairs (positions in `hessian_vars`, `a ≤ b`), or `None` for all pairs.
    fn hessian_pairs(&self) -> Option<&[(usize, usize)]>;
    /// `Σ_i w_i ∇²r_i` over `hessian_vars`, dense `h × h` row-major (both triangles); entries
    /// outside the declared pairs are zero.
    fn weighted_hessian(&self, x: &[f64], weights: &[f64], hess: &mut [f64]);
}

struct BlockOf<R> {
    name: String,
    rows: usize,
    vars: Vec<usize>,
    residual: R,
    hessian_vars: Vec<usize>,
    hessian_pairs: Option<Vec<(usize, usize)>>,
}

impl<R: Residual> BlockOf<R> {
    fn new(name: &str, rows: usize, vars: &[usize], residual: R) -> Self {
        let (hessian_vars, hessian_pairs) = match residual.hessian_pairs() {
            _ if residual.is_linear() => (Vec::new(), Some(Vec::new())),
            None => ((0..vars.len()).collect(), None),
            Some(pairs) => {
                let mut hv: Vec<usize> = pairs.iter().flat_map(|&(a, b)| [a, b]).filter(|&v| v < vars.len()).collect();
                hv.sort_unstable();
                hv.dedup();
                let position = |v: usize| hv.binary_search(&v).unwrap_or(0);
                let mut p: Vec<(usize, usize)> = pairs
                    .iter()
                    .filter(|&&(a, b)| a < vars.len() && b < vars.len())
                    .map(|&(a, b)| (position(a.min(b)), position(a.max(b))))
                    .collect();
                p.sort_unstable();
                p.dedup();
                (hv, Some(p))
            }
        };
        Self { name: name.to_string(), rows, vars: vars.to_vec(), residual, hessian_vars, hessian_pairs }
    }
}

impl<R: Residual> Block for BlockOf<R> {
    fn name(&self) -> &str {
        &self.name
    }
    fn rows(&self) -> usize {
        self.rows
    }
    fn vars(&self) -> &[usize] {
        &self.vars
    }
    fn is_linear(&self) -> bool {
        self.residual.is_linear()
    }
    fn value(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        self.residual.eval(x, out);
    }
    fn jacobian(&self, x: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let n = x.len();
        let mut xd: Vec<Dual64> = x.iter().map(|&v| Dual64::from(v)).collect();
        let mut od = vec![Dual64::from(0.0); self.rows];
        for j in 0..n {
            xd[j].eps = 1.0;
            od.iter_mut().for_each(|o| *o = Dual64::from(0.0));
            self.residual.eval(&xd, &mut od);
            for (i, o) in od.iter().enumerate() {
                jac[i * n + j] = o.eps;
            }
            xd[j].eps = 0.0;
        }
        if n == 0 {
            self.value(x, out);
        } else {
            for (o, d) in out.iter_mut().zip(&od) {
                *o = d.re;
            }
        }
    }
    fn hessian_vars(&self) -> &[usize] {
        &self.hessian_vars
    }
    fn hessian_pairs(&self) -> Option<&[(usize, usize)]> {
        self.hessian_pairs.as_deref()
    }
    fn weighted_hessian(&self, x: &[f64], weights: &[f64], hess: &mut [f64]) {
        let hv = &self.hessian_vars;
        let h = hv.len();
        hess.iter_mut().for_each(|v| *v = 0.0);
        if self.residual.is_linear() {
            return;
        }
        let mut xh: Vec<HyperDual64> = x.iter().map(|&v| HyperDual64::from(v)).collect();
        let mut oh = vec![HyperDual64::from(0.0); self.rows];
        let mut pass = |a: usize, b: usize, xh: &mut Vec<HyperDual64>| {
            xh[hv[a]].eps1 = 1.0;
            xh[hv[b]].eps2 = 1.0;
            oh.iter_mut().for_each(|o| *o = HyperDual64::from(0.0));
            self.residual.eval(xh, &mut oh);
            let v: f64 = oh.iter().zip(weights).map(|(o, w)| o.eps1eps2 * w).sum();
            hess[a * h + b] = v;
            hess[b * h + a] = v;
            xh[hv[a]].eps1 = 0.0;
            xh[hv[b]].eps2 = 0.0;
        };
        match &self.hessian_pairs {
            Some(pairs) => {
                for &(a, b) in pairs {
                    pass(a, b, &mut xh);
                }
            }
            None => {
                for a in 0..h {
                    for b in a..h {
                        pass(a, b, &mut xh);
                    }
                }
            }
        }
    }
}

/// A constraint block with its per-row lower and upper bounds.
type BoundedBlock = (Box<dyn Block>, Vec<f64>, Vec<f64>);

/// Assembles a [`Problem`] from variable sets, constraint blocks and cost terms.
#[derive(Default)]
pub struct ProblemBuilder {
    sets: Vec<(String, VarRange)>,
    x_lower: Vec<f64>,
    x_upper: Vec<f64>,
    x_initial: Vec<f64>,
    constraints: Vec<BoundedBlock>,
    costs: Vec<Box<dyn Block>>,
    /// A mistake found while adding, reported by `build`.
    error: Option<ProblemError>,
}

impl ProblemBuilder {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a set of variables with bounds (±∞ for none) and initial values.
    pub fn add_variables(&mut self, name: &str, lower: &[f64], upper: &[f64], initial: &[f64]) -> VarRange {
        let len = lower.len().min(upper.len()).min(initial.len());
        if (lower.len() != len || upper.len() != len || initial.len() != len) && self.error.is_none() {
            self.error = Some(ProblemError::BadBound {
                what: "variable set",
                name: name.to_string(),
                index: len,
                problem: format!(
                    "{} lower bounds, {} upper bounds and {} initial values",
                    lower.len(),
                    upper.len(),
                    initial.len()
                ),
            });
        }
        let range = VarRange { start: self.x_lower.len(), len };
        self.x_lower.extend_from_slice(&lower[..len]);
        self.x_upper.extend_from_slice(&upper[..len]);
        self.x_initial.extend_from_slice(&initial[..len]);
        self.sets.push((name.to_string(), range));
        range
    }

    /// Adds `n` free variables, all starting at `initial`.
    pub fn add_free_variables(&mut self, name: &str, n: usize, initial: f64) -> VarRange {
        self.add_variables(name, &vec![f64::NEG_INFINITY; n], &vec![f64::INFINITY; n], &vec![initial; n])
    }

    /// Adds a constraint block `lower ≤ r(x[vars]) ≤ upper` of `lower.len()` rows.
    pub fn add_constraint<R: Residual + 'static>(
        &mut self,
        name: &str,
        vars: &[usize],
        lower: &[f64],
        upper: &[f64],
        residual: R,
    ) {
        let block = BlockOf::new(name, lower.len(), vars, residual);
        self.constraints.push((Box::new(block), lower.to_vec(), upper.to_vec()));
    }

    /// Adds equality rows `r(x[vars]) = target`.
    pub fn add_equality<R: Residual + 'static>(&mut self, name: &str, vars: &[usize], target: &[f64], residual: R) {
        self.add_constraint(name, vars, target, target, residual);
    }

    /// Adds a cost term: the residual's single row is added to the objective.
    pub fn add_cost<R: Residual + 'static>(&mut self, name: &str, vars: &[usize], residual: R) {
        self.costs.push(Box::new(BlockOf::new(name, 1, vars, residual)));
    }

    /// Checks everything and computes the sparsity patterns.
    pub fn build(self) -> Result<Problem, ProblemError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let n = self.x_lower.len();
        if n == 0 {
            return Err(ProblemError::Empty);
        }
        self.check_variables()?;
        for (b, lo, hi) in &self.constraints {
            check_vars(b.as_ref(), n)?;
            check_rows(b.as_ref(), lo, hi)?;
        }
        for b in &self.costs {
            check_vars(b.as_ref(), n)?;
        }
        let jacobian = JacobianPattern::of(&self.constraints);
        let blocks = self.constraints.iter().map(|(b, _, _)| b.as_ref()).chain(self.costs.iter().map(|b| b.as_ref()));
        let hessian = HessianPattern::of(n, blocks);
        let constraint_hess_map = self.constraints.iter().map(|(b, _, _)| hessian.block_map(b.as_ref())).collect();
        let cost_hess_map = self.costs.iter().map(|b| hessian.block_map(b.as_ref())).collect();
        let (hess_rows, hess_cols): (Vec<usize>, Vec<usize>) = hessian.keys.iter().copied().unzip();
        Ok(Problem {
            n,
            sets: self.sets,
            x_lower: self.x_lower,
            x_upper: self.x_upper,
            x_initial: self.x_initial,
            c_lower: jacobian.c_lower,
            c_upper: jacobian.c_upper,
            constraints: self.constraints.into_iter().map(|(b, _, _)| b).collect(),
            costs: self.costs,
            row_offset: jacobian.row_offset,
            jac_offset: jacobian.jac_offset,
            jac_rows: jacobian.rows,
            jac_cols: jacobian.cols,
            hess_rows,
            hess_cols,
            constraint_hess_map,
            cost_hess_map,
        })
    }

    /// Every variable's bounds an interval, every initial value finite.
    fn check_variables(&self) -> Result<(), ProblemError> {
        for (name, r) in &self.sets {
            for i in 0..r.len {
                let (lo, hi, x0) = (self.x_lower[r.at(i)], self.x_upper[r.at(i)], self.x_initial[r.at(i)]);
                let bad = |problem: String| ProblemError::BadBound {
                    what: "variable set",
                    name: name.clone(),
                    index: i,
                    problem,
                };
                if lo.is_nan() || hi.is_nan() || lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                    return Err(bad(format!("bounds [{lo}, {hi}] are not an interval")));
                }
                if !x0.is_finite() {
                    return Err(bad(format!("initial value {x0} is not finite")));
                }
            }
        }
        Ok(())
    }
}

/// A block's variables exist (of `n`) and appear once each.
fn check_vars(b: &dyn Block, n: usize) -> Result<(), ProblemError> {
    let mut seen = std::collections::BTreeSet::new();
    for &v in b.vars() {
        if v >= n {
            return Err(ProblemError::BadBlock {
                name: b.name().into(),
                problem: format!("variable {v} does not exist ({n} variables)"),
            });
        }
        if !seen.insert(v) {
            return Err(ProblemError::BadBlock { name: b.name().into(), problem: format!("variable {v} given twice") });
        }
    }
    Ok(())
}

/// A constraint block's rows have bounds that are intervals.
fn check_rows(b: &dyn Block, lo: &[f64], hi: &[f64]) -> Result<(), ProblemError> {
    if lo.len() != hi.len() {
        return Err(ProblemError::BadBlock {
            name: b.name().into(),
            problem: "lower and upper bounds differ in length".into(),
        });
    }
    for (i, (l, u)) in lo.iter().zip(hi).enumerate() {
        if l.is_nan() || u.is_nan() || l > u || *l == f64::INFINITY || *u == f64::NEG_INFINITY {
            return Err(ProblemError::BadBound {
                what: "constraint",
                name: b.name().into(),
                index: i,
                problem: format!("bounds [{l}, {u}] are not an interval"),
            });
        }
    }
    Ok(())
}

/// Rows, bounds and the Jacobian pattern (row-major per block, dense over its variables).
struct JacobianPattern {
    row_offset: Vec<usize>,
    jac_offset: Vec<usize>,
    c_lower: Vec<f64>,
    c_upper: Vec<f64>,
    rows: Vec<usize>,
    cols: Vec<usize>,
}

impl JacobianPattern {
    fn of(constraints: &[BoundedBlock]) -> Self {
        let mut pattern = Self {
            row_offset: Vec::with_capacity(constraints.len()),
            jac_offset: Vec::with_capacity(constraints.len()),
            c_lower: Vec::new(),
            c_upper: Vec::new(),
            rows: Vec::new(),
            cols: Vec::new(),
        };
        for (b, lo, hi) in constraints {
            pattern.row_offset.push(pattern.c_lower.len());
            pattern.jac_offset.push(pattern.rows.len());
            for i in 0..b.rows() {
                for &v in b.vars() {
                    pattern.rows.push(pattern.c_lower.len() + i);
                    pattern.cols.push(v);
                }
            }
            pattern.c_lower.extend_from_slice(lo);
            pattern.c_upper.extend_from_slice(hi);
        }
        pattern
    }
}

/// The Hessian pattern: the diagonal (for regularisation), then per nonlinear block the upper
/// triangle over its Hessian variables (all pairs, or the declared ones plus their diagonal),
/// merged, in column-major order for CSC.
struct HessianPattern {
    /// (row, column) of each entry, row ≤ column, sorted by (column, row).
    keys: Vec<(usize, usize)>,
    /// Each key's position in `keys`.
    entries: BTreeMap<(usize, usize), usize>,
}

impl HessianPattern {
    fn of<'b>(n: usize, blocks: impl Iterator<Item = &'b dyn Block>) -> Self {
        let mut entries: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        for j in 0..n {
            entries.insert((j, j), 0);
        }
        for b in blocks {
            for key in Self::block_pairs(b) {
                entries.insert(key, 0);
            }
        }
        let mut keys: Vec<(usize, usize)> = entries.keys().copied().collect();
        keys.sort_by_key(|&(r, c)| (c, r));
        for (k, key) in keys.iter().enumerate() {
            entries.insert(*key, k);
        }
        Self { keys, entries }
    }

    /// The global pairs (row ≤ column) a block's second derivatives may fill.
    fn block_pairs(b: &dyn Block) -> Vec<(usize, usize)> {
        let hv = b.hessian_vars();
        let global = |a: usize| b.vars()[hv[a]];
        let mut pairs: Vec<(usize, usize)> = match b.hessian_pairs() {
            Some(p) => p.iter().copied().chain((0..hv.len()).map(|a| (a, a))).collect(),
            None => (0..hv.len()).flat_map(|a| (a..hv.len()).map(move |c| (a, c))).collect(),
        };
        pairs.sort_unstable();
        pairs.dedup();
        pairs.into_iter().map(|(a, c)| (global(a).min(global(c)), global(a).max(global(c)))).collect()
    }

    /// For each (a, c) of a block's dense h × h local Hessian, the pattern entry, or
    /// `usize::MAX` for pairs a sparse block leaves out (always zero); empty for a linear block.
    fn block_map(&self, b: &dyn Block) -> Vec<usize> {
        if b.is_linear() {
            return Vec::new();
        }
        let hv = b.hessian_vars();
        let h = hv.len();
        let mut map = vec![usize::MAX; h * h];
        let allowed = |a: usize, c: usize| match b.hessian_pairs() {
            None => true,
            Some(p) => a == c || p.binary_search(&(a.min(c), a.max(c))).is_ok(),
        };
        for a in 0..h {
            for c in 0..h {
                if allowed(a, c) {
                    let (ga, gc) = (b.vars()[hv[a]], b.vars()[hv[c]]);
                    map[a * h + c] = self.entries[&(ga.min(gc), ga.max(gc))];
                }
            }
        }
        map
    }
}

/// A built NLP with fixed sparsity.
pub struct Problem {
    n: usize,
    sets: Vec<(String, VarRange)>,
    pub(crate) x_lower: Vec<f64>,
    pub(crate) x_upper: Vec<f64>,
    pub(crate) x_initial: Vec<f64>,
    pub(crate) c_lower: Vec<f64>,
    pub(crate) c_upper: Vec<f64>,
    constraints: Vec<Box<dyn Block>>,
    costs: Vec<Box<dyn Block>>,
    row_offset: Vec<usize>,
    jac_offset: Vec<usize>,
    pub(crate) jac_rows: Vec<usize>,
    pub(crate) jac_cols: Vec<usize>,
    pub(crate) hess_rows: Vec<usize>,
    pub(crate) hess_cols: Vec<usize>,
    constraint_hess_map: Vec<Vec<usize>>,
    cost_hess_map: Vec<Vec<usize>>,
}

/// A non-finite number produced by a block.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("block `{block}` returned a non-finite {what}")]
pub struct NonFinite {
    /// The block's name.
    pub block: String,
    /// "value", "derivative" or "second derivative".
    pub what: &'static str,
}

/// Refuses new bounds `to` of another kind than `from` ([`Problem::same_structure`]'s: equal,
/// and each side finite or not), crossed, or NaN.
fn check_same_kind(from: (f64, f64), to: (f64, f64)) -> Result<(), String> {
    let kind = |(lo, hi): (f64, f64)| (lo == hi, lo.is_finite(), hi.is_finite());
    if to.0.is_nan() || to.1.is_nan() || to.0 > to.1 {
        return Err(format!("bounds [{}, {}] are not an interval", to.0, to.1));
    }
    if kind(from) != kind(to) {
        return Err(format!(
            "bounds [{}, {}] are of another kind than [{}, {}] (equal, or finite on each side, as they were)",
            to.0, to.1, from.0, from.1
        ));
    }
    Ok(())
}

fn gather(x: &[f64], vars: &[usize], local: &mut Vec<f64>) {
    local.clear();
    local.extend(vars.iter().map(|&v| x[v]));
}

impl Problem {
    /// Moves fixed variable `j` (its two bounds equal) to `value`: a segment started elsewhere,
    /// say. The structure stays the same ([`Problem::same_structure`]), so a solver set up for
    /// this problem serves it still (`Sqp::rebind`). Refused for a variable that is not fixed
    /// (other bounds could change the structure) or a value that is not finite.
    pub fn set_fixed(&mut self, j: usize, value: f64) -> Result<(), ProblemError> {
        let (name, index) = self.name_of_variable(j);
        let refuse = |problem: String| ProblemError::BadBound { what: "variable", name: name.clone(), index, problem };
        if j >= self.n {
            return Err(refuse(format!("no variable {j} in a problem of {}", self.n)));
        }
        if self.x_lower[j] != self.x_upper[j] {
            return Err(refuse(format!("is not fixed (bounds {} and {})", self.x_lower[j], self.x_upper[j])));
        }
        if !value.is_finite() {
            return Err(refuse(format!("cannot be fixed at {value}")));
        }
        (self.x_lower[j], self.x_upper[j]) = (value, value);
        Ok(())
    }

    /// Moves the bounds of variable `j` to `[lower, upper]` of the same kind (each side finite
    /// or infinite as it was, neither equal where they were not): a phase that has already
    /// lasted a while may end sooner, say. The structure stays the same
    /// ([`Problem::same_structure`]). Refused for bounds of another kind, crossed or NaN.
    pub fn set_variable_bounds(&mut self, j: usize, lower: f64, upper: f64) -> Result<(), ProblemError> {
        let (name, index) = self.name_of_variable(j);
        let refuse = |problem: String| ProblemError::BadBound { what: "variable", name: name.clone(), index, problem };
        if j >= self.n {
            return Err(refuse(format!("no variable {j} in a problem of {}", self.n)));
        }
        check_same_kind((self.x_lower[j], self.x_upper[j]), (lower, upper)).map_err(refuse)?;
        (self.x_lower[j], self.x_upper[j]) = (lower, upper);
        Ok(())
    }

    /// Moves the bounds of constraint row `i` to `[lower, upper]` of the same kind, as
    /// [`Problem::set_variable_bounds`] does a variable's.
    pub fn set_constraint_bounds(&mut self, i: usize, lower: f64, upper: f64) -> Result<(), ProblemError> {
        let m = self.c_lower.len();
        // The block holding row i: the last whose first row is at or before it.
        let (name, index) = self
            .constraints
            .iter()
            .zip(&self.row_offset)
            .rfind(|(_, r)| **r <= i)
            .map_or(("?".to_string(), i), |(b, r)| (b.name().to_string(), i - r));
        let refuse =
            |problem: String| ProblemError::BadBound { what: "constraint", name: name.clone(), index, problem };
        if i >= m {
            return Err(refuse(format!("no constraint row {i} in a problem of {m}")));
        }
        check_same_kind((self.c_lower[i], self.c_upper[i]), (lower, upper)).map_err(refuse)?;
        (self.c_lower[i], self.c_upper[i]) = (lower, upper);
        Ok(())
    }

    /// The variable set holding variable `j`, and `j`'s index in it.
    fn name_of_variable(&self, j: usize) -> (String, usize) {
        self.sets
            .iter()
            .find(|(_, r)| (r.start..r.start + r.len).contains(&j))
            .map_or(("?".to_string(), j), |(name, r)| (name.clone(), j - r.start))
    }

    /// Number of variables.
    pub fn num_variables(&self) -> usize {
        self.n
    }

    /// Number of constraint rows.
    pub fn num_constraints(&self) -> usize {
        self.c_lower.len()
    }

    /// Number of structural nonzeros of the constraint Jacobian.
    pub fn jacobian_nonzeros(&self) -> usize {
        self.jac_rows.len()
    }

    /// Number of structural nonzeros of the Hessian's upper triangle.
    pub fn hessian_nonzeros(&self) -> usize {
        self.hess_rows.len()
    }

    /// The variable sets, by name.
    pub fn variable_sets(&self) -> &[(String, VarRange)] {
        &self.sets
    }

    /// Initial point given when the variables were added.
    pub fn initial_point(&self) -> &[f64] {
        &self.x_initial
    }

    /// Variable bounds.
    pub fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.x_lower, &self.x_upper)
    }

    /// Constraint bounds.
    pub fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.c_lower, &self.c_upper)
    }

    /// The Jacobian's sparsity: row and column of each structural nonzero, in the order
    /// [`Problem::constraint_jacobian`] fills them.
    pub fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac_rows, &self.jac_cols)
    }

    /// The sparsity of the Lagrangian Hessian's upper triangle (row ≤ column): row and column
    /// of each structural nonzero, in the order [`Problem::lagrangian_hessian`] fills them
    /// (column-major, as a CSC matrix).
    pub fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess_rows, &self.hess_cols)
    }

    /// Whether `other` has this problem's structure: the same variables and rows, the same
    /// Jacobian and Hessian sparsity, and bounds of the same kind (equal, finite or infinite on
    /// each side) — so that a solver set up for one (the SQP's QPs) serves the other, with
    /// only values changed. A segment shifted in time is such a problem.
    pub fn same_structure(&self, other: &Problem) -> bool {
        let kind = |lo: f64, hi: f64| (lo == hi, lo.is_finite(), hi.is_finite());
        let same_kinds = |a: (&[f64], &[f64]), b: (&[f64], &[f64])| {
            a.0.len() == b.0.len() && (0..a.0.len()).all(|i| kind(a.0[i], a.1[i]) == kind(b.0[i], b.1[i]))
        };
        self.n == other.n
            && self.jac_rows == other.jac_rows
            && self.jac_cols == other.jac_cols
            && self.hess_rows == other.hess_rows
            && self.hess_cols == other.hess_cols
            && same_kinds(self.variable_bounds(), other.variable_bounds())
            && same_kinds(self.constraint_bounds(), other.constraint_bounds())
    }

    /// A hash of what [`Problem::same_structure`] compares: equal for problems of the same
    /// structure (and, but for a collision, different for others).
    pub fn structure_key(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        let kinds = |lo: &[f64], hi: &[f64], h: &mut std::collections::hash_map::DefaultHasher| {
            lo.len().hash(h);
            for (a, b) in lo.iter().zip(hi) {
                (a == b, a.is_finite(), b.is_finite()).hash(h);
            }
        };
        self.n.hash(&mut h);
        self.jac_rows.hash(&mut h);
        self.jac_cols.hash(&mut h);
        self.hess_rows.hash(&mut h);
        self.hess_cols.hash(&mut h);
        kinds(&self.x_lower, &self.x_upper, &mut h);
        kinds(&self.c_lower, &self.c_upper, &mut h);
        h.finish()
    }

    /// The names of the constraint blocks, with the first row of each, and of the cost terms.
    pub fn block_names(&self) -> (Vec<(&str, usize)>, Vec<&str>) {
        let constraints = self.constraints.iter().zip(&self.row_offset).map(|(b, &r)| (b.name(), r)).collect();
        (constraints, self.costs.iter().map(|b| b.name()).collect())
    }

    /// Every block with the first row of a constraint block (`None` for a cost term).
    pub(crate) fn blocks(&self) -> impl Iterator<Item = (&dyn Block, Option<usize>)> {
        let constraints = self.constraints.iter().zip(&self.row_offset).map(|(b, &r)| (b.as_ref(), Some(r)));
        constraints.chain(self.costs.iter().map(|b| (b.as_ref(), None)))
    }

    /// Objective value.
    pub fn objective(&self, x: &[f64]) -> Result<f64, NonFinite> {
        let mut local = Vec::new();
        let mut out = [0.0];
        let mut total = 0.0;
        for b in &self.costs {
            gather(x, b.vars(), &mut local);
            b.value(&local, &mut out);
            if !out[0].is_finite() {
                return Err(NonFinite { block: b.name().into(), what: "value" });
            }
            total += out[0];
        }
        Ok(total)
    }

    /// Objective value and dense gradient.
    pub fn objective_gradient(&self, x: &[f64], gradient: &mut [f64]) -> Result<f64, NonFinite> {
        gradient.iter_mut().for_each(|g| *g = 0.0);
        let mut local = Vec::new();
        let mut out = [0.0];
        let mut jac = Vec::new();
        let mut total = 0.0;
        for b in &self.costs {
            gather(x, b.vars(), &mut local);
            jac.resize(local.len(), 0.0);
            b.jacobian(&local, &mut out, &mut jac);
            if !out[0].is_finite() {
                return Err(NonFinite { block: b.name().into(), what: "value" });
            }
            if jac.iter().any(|v| !v.is_finite()) {
                return Err(NonFinite { block: b.name().into(), what: "derivative" });
            }
            total += out[0];
            for (k, &v) in b.vars().iter().enumerate() {
                gradient[v] += jac[k];
            }
        }
        Ok(total)
    }

    /// Constraint values.
    pub fn constraints(&self, x: &[f64], values: &mut [f64]) -> Result<(), NonFinite> {
        let mut local = Vec::new();
        for (b, &row) in self.constraints.iter().zip(&self.row_offset) {
            gather(x, b.vars(), &mut local);
            let out = &mut values[row..row + b.rows()];
            b.value(&local, out);
            if out.iter().any(|v| !v.is_finite()) {
                return Err(NonFinite { block: b.name().into(), what: "value" });
            }
        }
        Ok(())
    }

    /// Constraint values and the Jacobian's nonzeros in pattern order.
    pub fn constraint_jacobian(&self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]) -> Result<(), NonFinite> {
        let mut local = Vec::new();
        for ((b, &row), &at) in self.constraints.iter().zip(&self.row_offset).zip(&self.jac_offset) {
            gather(x, b.vars(), &mut local);
            let len = b.rows() * local.len();
            let out = &mut values[row..row + b.rows()];
            let jac = &mut jacobian[at..at + len];
            b.jacobian(&local, out, jac);
            if out.iter().any(|v| !v.is_finite()) {
                return Err(NonFinite { block: b.name().into(), what: "value" });
            }
            if jac.iter().any(|v| !v.is_finite()) {
                return Err(NonFinite { block: b.name().into(), what: "derivative" });
            }
        }
        Ok(())
    }

    /// Visits each nonlinear block's local Hessian of the Lagrangian `σ·∇²f + Σ λ_i ∇²c_i`: the
    /// closure receives the dense local matrix over the block's Hessian variables (row-major,
    /// `h × h`), where each entry lands in the Hessian pattern (`usize::MAX`: outside a sparse
    /// block's pattern) and whether the block is sparse. Linear blocks are skipped.
    pub(crate) fn for_each_hessian_block(
        &self,
        x: &[f64],
        objective_weight: f64,
        multipliers: &[f64],
        mut visit: impl FnMut(&mut [f64], &[usize], bool),
    ) -> Result<(), NonFinite> {
        let mut local = Vec::new();
        let mut hess = Vec::new();
        let weight = [objective_weight];
        for (b, map) in self.costs.iter().zip(&self.cost_hess_map) {
            if b.is_linear() {
                continue;
            }
            gather(x, b.vars(), &mut local);
            hess.resize(b.hessian_vars().len().pow(2), 0.0);
            b.weighted_hessian(&local, &weight, &mut hess);
            if hess.iter().any(|v| !v.is_finite()) {
                return Err(NonFinite { block: b.name().into(), what: "second derivative" });
            }
            visit(&mut hess, map, b.hessian_pairs().is_some());
        }
        for ((b, map), &row) in self.constraints.iter().zip(&self.constraint_hess_map).zip(&self.row_offset) {
            let w = &multipliers[row..row + b.rows()];
            if b.is_linear() || w.iter().all(|v| *v == 0.0) {
                continue;
            }
            gather(x, b.vars(), &mut local);
            hess.resize(b.hessian_vars().len().pow(2), 0.0);
            b.weighted_hessian(&local, w, &mut hess);
            if hess.iter().any(|v| !v.is_finite()) {
                return Err(NonFinite { block: b.name().into(), what: "second derivative" });
            }
            visit(&mut hess, map, b.hessian_pairs().is_some());
        }
        Ok(())
    }

    /// The exact Hessian of the Lagrangian's upper triangle, in pattern order.
    pub fn lagrangian_hessian(
        &self,
        x: &[f64],
        objective_weight: f64,
        multipliers: &[f64],
        hessian: &mut [f64],
    ) -> Result<(), NonFinite> {
        hessian.iter_mut().for_each(|h| *h = 0.0);
        self.for_each_hessian_block(x, objective_weight, multipliers, |local, map, _| {
            scatter_upper(local, map, hessian)
        })
    }
}

/// Adds a block's dense local Hessian (`k × k`, symmetric) into the global upper-triangle
/// values: both `(a, c)` and `(c, a)` map to the same global entry, so only `a ≤ c` is added.
pub(crate) fn scatter_upper(local: &[f64], map: &[usize], hessian: &mut [f64]) {
    let k = map.len().isqrt();
    for a in 0..k {
        for c in a..k {
            let at = map[a * k + c];
            if at != usize::MAX {
                hessian[at] += local[a * k + c];
            }
        }
    }
}

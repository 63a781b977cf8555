//! A block's local variables, declared as the block is assembled.
//!
//! A residual reads its variables by position. Counting those positions by hand (`x[16 + d]`,
//! a Hessian pair `(0, 7)`) ties the residual, its Hessian pairs and the code that lists its
//! variables to one order written three times. With [`Locals`] the assembly declares each group
//! of variables once; the positions it hands back are what the residual stores, reads and
//! pairs.
//!
//! ```
//! use dcm_nlp::{Locals, pairs_between};
//! let mut locals = Locals::new();
//! let duration = locals.one(7);
//! let velocity = locals.group([10, 11, 12]);
//! assert_eq!((duration, velocity), (0, [1, 2, 3]));
//! assert_eq!(locals.vars(), &[7, 10, 11, 12]);
//! assert_eq!(pairs_between(&[duration], &velocity), vec![(0, 1), (0, 2), (0, 3)]);
//! ```

/// The local variables of one block, in declaration order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Locals {
    vars: Vec<usize>,
}

impl Locals {
    /// No variables yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares the problem's variable `v`; its local position.
    pub fn one(&mut self, v: usize) -> usize {
        self.vars.push(v);
        self.vars.len() - 1
    }

    /// Declares each of `vs`, in order; their local positions.
    pub fn group<const N: usize>(&mut self, vs: [usize; N]) -> [usize; N] {
        vs.map(|v| self.one(v))
    }

    /// Declares each of `vs`, in order; their local positions.
    pub fn list(&mut self, vs: &[usize]) -> Vec<usize> {
        vs.iter().map(|&v| self.one(v)).collect()
    }

    /// The problem's variables, in declaration order: what the block is added with.
    pub fn vars(&self) -> &[usize] {
        &self.vars
    }
}

/// Every pair `(a, b)` with `a` from `left` and `b` from `right`: the Hessian pairs of terms
/// that multiply one group by another.
pub fn pairs_between(left: &[usize], right: &[usize]) -> Vec<(usize, usize)> {
    left.iter().flat_map(|&a| right.iter().map(move |&b| (a, b))).collect()
}

/// Every pair within `group`, each once (`a ≤ b`): the Hessian pairs of a term nonlinear in
/// all of them together.
pub fn pairs_within(group: &[usize]) -> Vec<(usize, usize)> {
    group.iter().enumerate().flat_map(|(i, &a)| group[i..].iter().map(move |&b| (a, b))).collect()
}

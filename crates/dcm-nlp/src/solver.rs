//! The one interface both methods implement: solve a [`Problem`] from its own initial point,
//! or warm-started from a primal point and, optionally, multipliers.

use std::time::Instant;

use crate::interior::InteriorPoint;
use crate::problem::Problem;
use crate::settings::{Method, Settings};
use crate::solution::{Multipliers, SolveResult};
use crate::sqp::Sqp;

/// An NLP solver for one problem. Keep it to solve the same problem again from other starts:
/// what it set up (the SQP's QPs, the interior point's factorisation) is reused.
pub trait Solver {
    /// The problem it solves.
    fn problem(&self) -> &Problem;

    /// Its settings.
    fn settings(&self) -> &Settings;

    /// Solves from `x0` (moved inside the bounds first), warm-started with `multipliers` when
    /// given (in the convention of [`SolveResult`], e.g. a previous result's
    /// [`SolveResult::multipliers`]). A start of the wrong length or with a non-finite entry,
    /// or multipliers that do not fit, end it at once with [`crate::Status::NumericalError`]
    /// and say why.
    fn solve_from(&mut self, x0: &[f64], multipliers: Option<Multipliers<'_>>) -> SolveResult {
        let start = Instant::now();
        match SolveResult::refused_start(self.problem(), x0, multipliers, start) {
            Some(refused) => refused,
            None => self.solve_checked(x0, multipliers, start),
        }
    }

    /// The method's own solve from a start [`Solver::solve_from`] has checked (`start`: when
    /// the solve began). Call `solve_from`: this one trusts its input.
    #[doc(hidden)]
    fn solve_checked(&mut self, x0: &[f64], multipliers: Option<Multipliers<'_>>, start: Instant) -> SolveResult;

    /// Solves from the problem's initial point, without multipliers.
    fn solve(&mut self) -> SolveResult {
        let x0 = self.problem().initial_point().to_vec();
        self.solve_from(&x0, None)
    }
}

/// The solver `settings.method` names, for `problem`.
pub fn solver_for<'p>(problem: &'p Problem, settings: Settings) -> Box<dyn Solver + 'p> {
    match settings.method {
        Method::InteriorPoint => Box::new(InteriorPoint::new(problem, settings)),
        Method::Sqp => Box::new(Sqp::new(problem, settings)),
    }
}

//! Tests of the NLP layer and the SQP solver: the Hock–Schittkowski collection, derivatives
//! against finite differences, and the failure statuses.

use proptest::prelude::*;

use super::hock_schittkowski::collection;
use super::*;
use crate::residual;

fn solve(problem: &Problem) -> SolveResult {
    Sqp::new(problem, Settings::default()).solve()
}

#[test]
fn hock_schittkowski_problems_converge_to_the_published_optimum() {
    let mut failures = Vec::new();
    for t in collection() {
        let r = solve(&t.problem);
        let tolerance = 1e-6 * t.reference_objective.abs().max(1.0);
        let error = (r.objective - t.reference_objective).abs();
        println!(
            "{:<22} {:<14} {:>3} iterations  f = {:<+.10e} (published {:+.10e})  KKT {:.1e}  {:.2} ms",
            t.name,
            r.status.name(),
            r.iteration_count(),
            r.objective,
            t.reference_objective,
            r.kkt.max(),
            r.solve_ms
        );
        if r.status != Status::Converged || error > tolerance || r.kkt.max() > 1e-8 {
            failures.push(format!(
                "{}: {:?} ({}), f error {error:.2e}, KKT {:.2e}",
                t.name,
                r.status,
                r.message,
                r.kkt.max()
            ));
        }
        if let Some(x) = &t.reference_x {
            let dx = r.x.iter().zip(x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            if dx > 1e-4 {
                failures.push(format!("{}: x differs from the published point by {dx:.2e}", t.name));
            }
        }
    }
    assert!(collection().len() >= 16);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Settings whose steps all come from Clarabel's QP (no EQP on an active set).
fn clarabel_steps() -> Settings {
    Settings { sqp: SqpSettings { active_set_steps: false, ..SqpSettings::default() }, ..Settings::default() }
}

#[test]
fn qp_solver_is_built_once_and_updated_in_place() {
    let t = collection().into_iter().find(|t| t.name == "HS71").expect("HS71");
    // Every step from Clarabel (with the EQPs, HS71 needs no Clarabel QP at all).
    let mut sqp = Sqp::new(&t.problem, clarabel_steps());
    let first = sqp.solve();
    assert_eq!(first.status, Status::Converged);
    assert!(first.iteration_count() > 2);
    assert_eq!(first.qp_builds, 2, "one Clarabel solver for the steps and one for the probe, for all iterations");
    let again = sqp.solve();
    assert_eq!(again.qp_builds, 0, "a second solve reuses the solver");
    assert_eq!(again.status, Status::Converged);
}

#[test]
fn warm_start_from_the_solution_converges_at_once() {
    let t = collection().into_iter().find(|t| t.name == "HS43").expect("HS43");
    let mut sqp = Sqp::new(&t.problem, Settings::default());
    let cold = sqp.solve();
    let warm = sqp.solve_from(&cold.x, Some(cold.multipliers()));
    assert_eq!(warm.status, Status::Converged);
    assert!(warm.iteration_count() <= 1, "{} iterations", warm.iteration_count());
}

residual!(Quadratic, |x| [x[0].powi(2) + x[1].powi(2)]);
residual!(Disk, |x| [x[0].powi(2) + x[1].powi(2)]);
residual!(linear SumXY, |x| [x[0] + x[1]]);
residual!(linear MinusX, |x| [-x[0]]);
residual!(linear Difference, |x| [x[0] - x[1]]);

/// x² + y² ≤ 1 and x + y ≥ 3, which cannot both hold (both solvers' infeasibility test).
pub(crate) fn disk_and_line() -> Problem {
    let mut b = ProblemBuilder::new();
    let v = b.add_free_variables("xy", 2, 0.0).indices();
    b.add_cost("quadratic", &v, Quadratic);
    b.add_constraint("disk", &v, &[f64::NEG_INFINITY], &[1.0], Disk);
    b.add_constraint("line", &v, &[3.0], &[f64::INFINITY], SumXY);
    b.build().expect("problem")
}

#[test]
fn an_infeasible_problem_ends_infeasible() {
    let p = disk_and_line();
    let r = solve(&p);
    assert_eq!(r.status, Status::Infeasible, "{}", r.message);
    assert!(r.iteration_count() < Settings::default().max_iterations);
    // The least-violation point is on the diagonal, at the disk's edge.
    assert!((r.x[0] - r.x[1]).abs() < 1e-4 && (r.x[0] - 0.5f64.sqrt()).abs() < 1e-3, "{:?}", r.x);
}

#[test]
fn an_unbounded_problem_ends_unbounded() {
    // minimise −x subject to x − y = 0: x = y → ∞.
    let mut b = ProblemBuilder::new();
    let v = b.add_free_variables("xy", 2, 0.0).indices();
    b.add_cost("minus_x", &v[..1], MinusX);
    b.add_equality("diagonal", &v, &[0.0], Difference);
    let p = b.build().expect("problem");
    let r = solve(&p);
    assert_eq!(r.status, Status::Unbounded, "{}", r.message);
}

struct NanBlock;
impl Residual for NanBlock {
    fn eval<T: crate::Scalar>(&self, x: &[T], out: &mut [T]) {
        // sqrt of a negative number: NaN for every x.
        out[0] = (-(x[0] * x[0]) - 1.0).sqrt();
    }
}

#[test]
fn a_nan_from_a_block_is_reported_with_its_name() {
    let mut b = ProblemBuilder::new();
    let v = b.add_free_variables("x", 1, 0.5).indices();
    b.add_cost("quadratic", &[v[0]], QuadraticOne);
    b.add_equality("broken_block", &v, &[0.0], NanBlock);
    let p = b.build().expect("problem");
    let r = solve(&p);
    assert_eq!(r.status, Status::NumericalError);
    assert!(r.message.contains("broken_block"), "{}", r.message);
}
residual!(QuadraticOne, |x| [x[0].powi(2)]);

#[test]
fn bad_problems_are_refused_when_built() {
    let mut b = ProblemBuilder::new();
    b.add_variables("x", &[1.0], &[0.0], &[0.5]);
    assert!(matches!(b.build(), Err(ProblemError::BadBound { .. })));
    let mut b = ProblemBuilder::new();
    let v = b.add_free_variables("x", 1, 0.0).indices();
    b.add_cost("twice", &[v[0], v[0]], Quadratic);
    assert!(matches!(b.build(), Err(ProblemError::BadBlock { .. })));
    let mut b = ProblemBuilder::new();
    b.add_free_variables("x", 1, 0.0);
    b.add_cost("missing", &[3], QuadraticOne);
    assert!(matches!(b.build(), Err(ProblemError::BadBlock { .. })));
    let mut b = ProblemBuilder::new();
    b.add_free_variables("x", 1, f64::NAN);
    assert!(matches!(b.build(), Err(ProblemError::BadBound { .. })));
    let mut b = ProblemBuilder::new();
    b.add_variables("x", &[0.0, 0.0], &[1.0], &[0.5, 0.5]);
    assert!(matches!(b.build(), Err(ProblemError::BadBound { .. })), "slices of different lengths");
    assert!(Settings::builder().tolerance(-1.0).build().is_err());
    assert!(Settings::builder().tolerance(1e-9).max_iterations(50).build().is_ok());
}

/// The derivative test on `p` at `x` with the tolerances the collection's tests use: `Err` with
/// the first mismatch.
pub(crate) fn check_block_derivatives(p: &Problem, x: &[f64], weights: &[f64]) -> Result<(), String> {
    match check_derivatives(p, x, weights, 1e-6, 1e-5).map_err(|e| e.to_string())?.first() {
        None => Ok(()),
        Some(d) => Err(format!("{:?}[{},{}]: AD {} vs FD {}", d.term, d.row, d.col, d.analytic, d.finite_difference)),
    }
}

/// A residual that evaluates on the real parts only (`re()`): its value is right, its
/// derivatives are lost.
struct Flattened;
impl Residual for Flattened {
    fn eval<T: crate::Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = T::from(x[0].re() * x[0].re());
    }
}

/// The derivative test finds derivatives that are wrong, and only those: the flattened
/// residual's gradient and Jacobian entries (0 against 2x = 1.4), not the exact block's.
#[test]
fn the_derivative_test_finds_lost_derivatives() {
    let mut b = ProblemBuilder::new();
    let x = b.add_free_variables("x", 2, 0.0).indices();
    b.add_cost("flattened", &x[..1], Flattened);
    b.add_constraint("flattened", &x[..1], &[0.0], &[1.0], Flattened);
    b.add_constraint("exact", &x[1..], &[0.0], &[1.0], QuadraticOne);
    let p = b.build().expect("problem");
    let mismatches = check_derivatives(&p, &[0.7, 0.3], &[2.0, 3.0], 1e-6, 1e-5).expect("finite");
    let of = |term| mismatches.iter().filter(|d| d.term == term).count();
    assert_eq!((of(DerivativeTerm::Gradient), of(DerivativeTerm::Jacobian)), (1, 1), "{mismatches:?}");
    assert!(mismatches.iter().all(|d| d.col == 0 && (d.finite_difference - 1.4).abs() < 1e-6), "{mismatches:?}");
}

/// x₀² x₁ with a declared Hessian that leaves out the cross pair (0, 1): wrong, and the
/// problem-wide test (which checks declared pairs only) cannot see it.
struct MissingPair;
impl Residual for MissingPair {
    fn eval<T: crate::Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x[0] * x[0] * x[1];
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 0)])
    }
}

/// The block-wise check finds a lost derivative, a Hessian pair left out and nothing else: the
/// flattened block's Jacobian, the missing pair's Hessian, and the exact block clean.
#[test]
fn the_block_check_finds_lost_derivatives_and_pairs_left_out() {
    let mut b = ProblemBuilder::new();
    let x = b.add_free_variables("x", 4, 0.0).indices();
    b.add_constraint("flattened", &x[..1], &[0.0], &[1.0], Flattened);
    b.add_constraint("missing pair", &x[1..3], &[0.0], &[1.0], MissingPair);
    b.add_constraint("exact", &x[3..], &[0.0], &[1.0], QuadraticOne);
    b.add_cost("cost", &x[1..3], MissingPair);
    let p = b.build().expect("problem");
    let at = [0.7, 0.3, -0.4, 0.9];
    let checks = check_blocks(&p, &at, &[2.0, 3.0, 0.5], 1e-6).expect("finite");
    let of = |name: &str, cost: bool| checks.iter().find(|c| c.name == name && c.cost == cost).expect("block").clone();
    assert!(of("flattened", false).jacobian_error > 0.1, "{checks:?}");
    let missing = of("missing pair", false);
    // ∂²(x₁² x₂)/∂x₁∂x₂ = 2 x₁ = 0.6, declared 0, weighted by 3: error 1.8 / 1.8 = 1.
    assert!(missing.jacobian_error < 1e-6 && missing.hessian_error > 0.5, "{missing:?}");
    assert!(of("cost", true).hessian_error > 0.5, "{checks:?}");
    let exact = of("exact", false);
    assert!(exact.jacobian_error < 1e-6 && exact.hessian_error < 1e-6, "{exact:?}");
    // The problem-wide test sees the cross pair only where some block declares it: here none.
    let mismatches = check_derivatives(&p, &at, &[2.0, 3.0, 0.5], 1e-6, 1e-5).expect("finite");
    assert!(mismatches.iter().all(|d| d.term != DerivativeTerm::Hessian || d.row == d.col), "{mismatches:?}");
}

#[test]
fn per_method_settings_are_checked_with_their_names() {
    let bad = InteriorPointSettings { mu_init: 0.0, ..Default::default() };
    let e = Settings::builder().interior_point(bad).build().expect_err("mu_init 0");
    assert_eq!(e.name, "interior_point.mu_init");
    let bad = SqpSettings { armijo: 0.7, ..Default::default() };
    assert_eq!(Settings::builder().sqp(bad).build().expect_err("armijo").name, "sqp.armijo");
    assert!(Settings::builder().interior_point(InteriorPointSettings::default()).build().is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn block_derivatives_match_finite_differences(
        seed in proptest::collection::vec(-1.0f64..1.0, 7),
        weights in proptest::collection::vec(-2.0f64..2.0, 4),
    ) {
        for t in collection() {
            let p = &t.problem;
            // Around the start point, within the bounds.
            let (xl, xu) = p.variable_bounds();
            let x: Vec<f64> = p.initial_point().iter().enumerate()
                .map(|(j, x0)| (x0 + seed[j % seed.len()]).clamp(xl[j], xu[j]))
                .collect();
            let w: Vec<f64> = (0..p.num_constraints()).map(|i| weights[i % weights.len()]).collect();
            if let Err(e) = check_block_derivatives(p, &x, &w) {
                prop_assert!(false, "{}: {}", t.name, e);
            }
            for block in check_blocks(p, &x, &w, 1e-5).expect("finite") {
                prop_assert!(
                    block.jacobian_error < 1e-5 && block.hessian_error < 1e-4,
                    "{}: {:?}", t.name, block
                );
            }
        }
    }
}

residual!(Rosenbrock, |x| [(-x[0] + 1.0).powi(2) + (x[1] - x[0].powi(2)).powi(2) * 100.0]);

#[test]
fn unconstrained_rosenbrock_converges() {
    let mut b = ProblemBuilder::new();
    let v = b.add_variables("xy", &[f64::NEG_INFINITY; 2], &[f64::INFINITY; 2], &[-1.2, 1.0]).indices();
    b.add_cost("rosenbrock", &v, Rosenbrock);
    let p = b.build().expect("problem");
    let r = solve(&p);
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!((r.x[0] - 1.0).abs() < 1e-6 && (r.x[1] - 1.0).abs() < 1e-6, "{:?}", r.x);
}

#[test]
fn limits_end_the_solve_with_their_status() {
    let t = collection().into_iter().find(|t| t.name == "HS71").expect("HS71");
    let settings = Settings::builder().max_iterations(2).build().expect("settings");
    let r = Sqp::new(&t.problem, settings).solve();
    assert_eq!(r.status, Status::MaxIterations, "{}", r.message);
    assert_eq!(r.iteration_count(), 2);
    let settings = Settings::builder().max_time(1e-9).build().expect("settings");
    let r = Sqp::new(&t.problem, settings).solve();
    assert_eq!(r.status, Status::TimeLimit, "{}", r.message);
}

#[test]
fn iteration_statistics_are_recorded() {
    let t = collection().into_iter().find(|t| t.name == "HS100").expect("HS100");
    let r = solve(&t.problem);
    assert!(!r.iterations.is_empty());
    for it in &r.iterations {
        let own = it.sqp().expect("an SQP iteration");
        // A step on the predicted active set needs no Clarabel iterations; any other does.
        let clarabel = own.step_source != StepSource::PredictedActiveSet;
        assert_eq!(own.qp_iterations > 0, clarabel, "{own:?}");
        assert!(it.step_ms > 0.0 && it.step_length > 0.0 && it.step_length <= 1.0);
        assert!(it.objective.is_finite() && it.constraint_violation >= 0.0);
    }
    // The residuals fall by orders of magnitude from the first iteration to the solution.
    assert!(r.kkt.max() < 1e-6 * r.iterations[0].kkt.max(), "{:?} → {:?}", r.iterations[0].kkt, r.kkt);
}

residual!(Distance12, |x| [(x[0] - 1.0).powi(2) + (x[1] - 2.0).powi(2)]);

#[test]
fn variables_with_equal_bounds_stay_fixed() {
    let mut b = ProblemBuilder::new();
    let v = b.add_variables("xy", &[f64::NEG_INFINITY, 0.5], &[f64::INFINITY, 0.5], &[3.0, 0.5]).indices();
    b.add_cost("distance", &v, Distance12);
    let p = b.build().expect("problem");
    let r = solve(&p);
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert_eq!(r.x[1], 0.5);
    assert!((r.x[0] - 1.0).abs() < 1e-9);
    // ∂f/∂y = 2(y − 2) = −3 is balanced by the bound multiplier.
    assert!((r.bound_multipliers[1] - 3.0).abs() < 1e-6, "{:?}", r.bound_multipliers);
}

#[test]
fn active_set_steps_change_the_path_not_the_optimum() {
    let without = clarabel_steps();
    let mut predicted = 0;
    for t in collection() {
        let with = solve(&t.problem);
        let plain = Sqp::new(&t.problem, without.clone()).solve();
        assert_eq!(with.status, Status::Converged, "{}: {}", t.name, with.message);
        assert_eq!(plain.status, Status::Converged, "{}: {}", t.name, plain.message);
        let scale = t.reference_objective.abs().max(1.0);
        assert!(
            (with.objective - plain.objective).abs() <= 1e-6 * scale,
            "{}: {} vs {}",
            t.name,
            with.objective,
            plain.objective
        );
        assert!(plain.iterations.iter().all(|it| it.sqp().is_some_and(|own| own.step_source == StepSource::Qp)));
        predicted += with
            .iterations
            .iter()
            .filter(|it| it.sqp().is_some_and(|own| own.step_source == StepSource::PredictedActiveSet))
            .count();
    }
    // The collection's longer solves end on the active set the QPs settled on.
    assert!(predicted >= 10, "{predicted} steps on a predicted active set");
}

#[test]
fn a_warm_start_takes_its_first_step_on_the_active_set_its_multipliers_name() {
    let t = collection().into_iter().find(|t| t.name == "HS71").expect("HS71");
    let mut sqp = Sqp::new(&t.problem, Settings::default());
    let cold = sqp.solve();
    // Off the solution, so that there is a step to take.
    let moved: Vec<f64> = cold.x.iter().map(|v| v + 1e-3).collect();
    let warm = sqp.solve_from(&moved, Some(cold.multipliers()));
    assert_eq!(warm.status, Status::Converged, "{}", warm.message);
    let first = warm.iterations.first().and_then(|it| it.sqp()).expect("an SQP iteration");
    assert_eq!(first.step_source, StepSource::PredictedActiveSet);
    assert_eq!(first.qp_iterations, 0, "no Clarabel solve");
    assert!((warm.objective - cold.objective).abs() < 1e-8);
}

residual!(Distance34, |x| [(x[0] - 3.0).powi(2) + (x[1] - 4.0).powi(2)]);

/// (x − 3)² + (y − 4)² on a box and under x + y ≤ `sum`: the box and the row change values
/// between problems, not structure (unless `free_y`: y unbounded above).
fn boxed_distance(hi: f64, sum: f64, free_y: bool) -> Problem {
    let mut b = ProblemBuilder::new();
    let y_hi = if free_y { f64::INFINITY } else { hi };
    let v = b.add_variables("xy", &[0.0, 0.0], &[hi, y_hi], &[0.0, 0.0]).indices();
    b.add_cost("distance", &v, Distance34);
    b.add_constraint("sum", &v, &[f64::NEG_INFINITY], &[sum], SumXY);
    b.build().expect("problem")
}

#[test]
fn a_cold_start_takes_its_first_step_from_the_eqp_before_any_clarabel_qp() {
    // From (0, 0) no row is violated: the first EQP is the unconstrained Newton step, whose
    // solution names the set (the sum row, y at its bound) that the loop then settles on.
    let problem = boxed_distance(2.5, 4.0, false);
    let r = Sqp::new(&problem, Settings::default()).solve();
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    let first = r.iterations.first().and_then(|it| it.sqp()).expect("an SQP iteration");
    assert_eq!(first.step_source, StepSource::PredictedActiveSet);
    assert_eq!(r.qp_builds, 0, "no Clarabel solver was needed");
    // The projection of (3, 4) onto x + y ≤ 4 within [0, 2.5]²: (1.5, 2.5).
    assert!((r.x[0] - 1.5).abs() < 1e-7 && (r.x[1] - 2.5).abs() < 1e-7, "{:?}", r.x);
}

#[test]
fn a_problem_of_the_same_structure_reuses_the_qps() {
    let first = boxed_distance(2.5, 4.0, false);
    let mut sqp = Sqp::new(&first, clarabel_steps());
    let cold = sqp.solve();
    assert_eq!(cold.status, Status::Converged, "{}", cold.message);
    assert_eq!(cold.qp_builds, 1);
    // Other bounds, the same kinds: the QP is updated in place.
    let second = boxed_distance(3.0, 5.0, false);
    assert!(first.same_structure(&second));
    let mut sqp = sqp.rebind(&second);
    let warm = sqp.solve_from(&cold.x, Some(cold.multipliers()));
    assert_eq!(warm.status, Status::Converged, "{}", warm.message);
    assert_eq!(warm.qp_builds, 0, "no new Clarabel solver");
    // The projection of (3, 4) onto x + y ≤ 5 within [0, 3]²: (2, 3). (Clarabel's step ends
    // 4e-6 inside y ≤ 3 with a multiplier of 8e-6 there: complementarity 6e-11, converged.)
    assert!((warm.x[0] - 2.0).abs() < 1e-5 && (warm.x[1] - 3.0).abs() < 1e-5, "{:?}", warm.x);
    // A bound that disappears changes the QP's rows: set up again.
    let third = boxed_distance(3.0, 5.0, true);
    assert!(!second.same_structure(&third));
    let again = sqp.rebind(&third).solve_from(&warm.x, None);
    assert_eq!(again.status, Status::Converged, "{}", again.message);
    assert_eq!(again.qp_builds, 1);
}

residual!(linear SumXYZ, |x| [x[0] + x[1] + x[2]]);

#[test]
fn the_augmentation_acts_on_the_equality_rows_of_at_most_the_settings_entries() {
    // Two equalities, of two and three entries, and an inequality of two.
    let mut b = ProblemBuilder::new();
    let v = b.add_free_variables("xyz", 3, 0.0).indices();
    b.add_cost("distance", &v[..2], Distance34);
    b.add_equality("difference", &v[..2], &[0.0], Difference);
    b.add_equality("total", &v, &[6.0], SumXYZ);
    b.add_constraint("sum", &v[..2], &[f64::NEG_INFINITY], &[10.0], SumXY);
    let p = b.build().expect("problem");
    let of = |entries| crate::qp::StepQp::new(&p, false, entries, 1e-10, 200, false).expect("QP");
    assert_eq!(of(Some(2)).augmentable_rows(), &[true, false, false]);
    assert_eq!(of(Some(3)).augmentable_rows(), &[true, true, false]);
    assert_eq!(of(None).augmentable_rows(), &[false, false, false]);
    // Whichever rows take part, the solution is the same: x = y = 3.5, z = −1.
    for entries in [0, 2, 16] {
        let settings = Settings {
            sqp: SqpSettings { augmentation_row_entries: entries, ..SqpSettings::default() },
            ..clarabel_steps()
        };
        let r = Sqp::new(&p, settings).solve();
        assert_eq!(r.status, Status::Converged, "{entries}: {}", r.message);
        assert!(
            (r.x[0] - 3.5).abs() < 1e-6 && (r.x[1] - 3.5).abs() < 1e-6 && (r.x[2] + 1.0).abs() < 1e-6,
            "{entries}: {:?}",
            r.x
        );
    }
}

/// `max_soc` = 0 turns the second-order corrections off: no iteration reports one, where the
/// default takes them on some problems of the collection (so the setting is what changed),
/// and every problem still converges.
#[test]
fn no_second_order_correction_is_taken_when_max_soc_is_zero() {
    let corrected = |r: &SolveResult| r.iterations.iter().filter(|i| i.second_order_correction).count();
    let without = Settings { sqp: SqpSettings { max_soc: 0, ..SqpSettings::default() }, ..Settings::default() };
    let mut with_default = 0;
    for t in collection() {
        with_default += corrected(&solve(&t.problem));
        let r = Sqp::new(&t.problem, without.clone()).solve();
        assert_eq!(corrected(&r), 0, "{}: a correction with max_soc = 0", t.name);
        // The corrections shorten paths; the collection converges without them too.
        assert_eq!(r.status, Status::Converged, "{}: {}", t.name, r.message);
    }
    assert!(with_default > 0, "the default took no correction on the collection: the test shows nothing");
}

/// The distance to (3, 4) with x fixed at `x` and y in [0, 10].
fn fixed_x_distance(x: f64) -> Problem {
    let mut b = ProblemBuilder::new();
    let v = b.add_variables("xy", &[x, 0.0], &[x, 10.0], &[x, 0.0]).indices();
    b.add_cost("distance", &v, Distance34);
    b.add_constraint("sum", &v, &[f64::NEG_INFINITY], &[10.0], SumXY);
    b.build().expect("problem")
}

/// A fixed variable moved in place (a segment started where it was measured, tick after
/// tick): the structure stays, so the solver moves between two such problems in turn with its
/// QPs (Rust lets a problem change only while no solver holds it), and each solve reaches the
/// solution of the problem built afresh at that value.
#[test]
fn a_fixed_variable_moves_in_place_and_the_solver_follows() {
    let (mut first, mut second) = (fixed_x_distance(1.0), fixed_x_distance(1.0));
    let mut sqp = Sqp::new(&first, clarabel_steps());
    let cold = sqp.solve();
    assert_eq!(cold.status, Status::Converged, "{}", cold.message);
    second.set_fixed(0, 2.0).expect("x is fixed");
    assert!(second.same_structure(&first));
    assert_eq!(second.variable_bounds(), fixed_x_distance(2.0).variable_bounds());
    let mut sqp = sqp.rebind(&second);
    let warm = sqp.solve_from(&cold.x, Some(cold.multipliers()));
    let fresh = Sqp::new(&fixed_x_distance(2.0), clarabel_steps()).solve_from(&cold.x, Some(cold.multipliers()));
    assert_eq!(warm.status, Status::Converged, "{}", warm.message);
    assert_eq!(warm.qp_builds, 0, "the QPs moved with the solver");
    assert!((warm.x[0] - 2.0).abs() < 1e-12 && (warm.x[1] - 4.0).abs() < 1e-7, "{:?}", warm.x);
    // The same solution as the problem built afresh at 2 (which sets up its Clarabel QP anew).
    assert!(warm.x.iter().zip(&fresh.x).all(|(a, b)| (a - b).abs() < 1e-7), "{:?} against {:?}", warm.x, fresh.x);
    // The first problem is free again once the solver has moved on: the next tick's.
    first.set_fixed(0, 3.0).expect("x is fixed");
    let again = sqp.rebind(&first).solve_from(&warm.x, Some(warm.multipliers()));
    assert_eq!((again.status, again.qp_builds), (Status::Converged, 0), "{}", again.message);
    assert!((again.x[0] - 3.0).abs() < 1e-12 && (again.x[1] - 4.0).abs() < 1e-7, "{:?}", again.x);
    // Only a fixed variable moves, only to a finite value, only one that exists.
    for (j, value, expected) in
        [(1, 2.0, "is not fixed"), (0, f64::NAN, "cannot be fixed at NaN"), (2, 1.0, "no variable 2")]
    {
        match first.set_fixed(j, value) {
            Err(ProblemError::BadBound { problem, .. }) => assert!(problem.contains(expected), "{problem}"),
            other => panic!("{j} {value}: {other:?}"),
        }
    }
    assert_eq!(first.variable_bounds(), fixed_x_distance(3.0).variable_bounds(), "a refusal changes nothing");
}

/// A solver parked while its problem's bounds move in place (a phase that has lasted a while
/// may end sooner) and resumed on it keeps its QPs and reaches the solution of the problem
/// built afresh with those bounds; bounds of another kind are refused by name, and a workspace
/// resumed on a problem of another structure sets its QPs up again.
#[test]
fn bounds_move_in_place_and_a_parked_solver_resumes_on_them() {
    let mut problem = fixed_x_distance(1.0);
    let mut sqp = Sqp::new(&problem, clarabel_steps());
    let cold = sqp.solve();
    assert_eq!(cold.status, Status::Converged, "{}", cold.message);
    let parked = sqp.into_workspace();
    // y may now be at most 3 (it was 10), and x + y at most 3.5: the optimum moves to y = 2.5.
    problem.set_variable_bounds(1, 0.0, 3.0).expect("same kind");
    problem.set_constraint_bounds(0, f64::NEG_INFINITY, 3.5).expect("same kind");
    let warm = parked.resume(&problem).solve_from(&cold.x, Some(cold.multipliers()));
    assert_eq!((warm.status, warm.qp_builds), (Status::Converged, 0), "{}", warm.message);
    assert!((warm.x[1] - 2.5).abs() < 1e-7, "{:?}", warm.x);
    for (refused, expected) in [
        (problem.set_variable_bounds(1, 0.0, f64::INFINITY), "another kind"),
        (problem.set_variable_bounds(1, 2.0, 2.0), "another kind"),
        (problem.set_variable_bounds(1, 3.0, 1.0), "not an interval"),
        (problem.set_variable_bounds(0, 1.0, 1.5), "another kind"),
        (problem.set_constraint_bounds(0, 0.0, 3.5), "another kind"),
        (problem.set_constraint_bounds(0, f64::NEG_INFINITY, f64::NAN), "not an interval"),
        (problem.set_variable_bounds(5, 0.0, 1.0), "no variable 5"),
        (problem.set_constraint_bounds(1, 0.0, 1.0), "no constraint row 1"),
    ] {
        match refused {
            Err(ProblemError::BadBound { problem, .. }) => assert!(problem.contains(expected), "{problem}"),
            other => panic!("{expected}: {other:?}"),
        }
    }
    // Another structure: the workspace does not carry its QPs over.
    let mut b = ProblemBuilder::new();
    let v = b.add_variables("xy", &[0.0, 0.0], &[10.0, 10.0], &[0.0, 0.0]).indices();
    b.add_cost("distance", &v, Distance34);
    let other = b.build().expect("problem");
    let mut sqp = Sqp::new(&problem, clarabel_steps());
    let _ = sqp.solve();
    let fresh = sqp.into_workspace().resume(&other).solve();
    assert_eq!(fresh.status, Status::Converged, "{}", fresh.message);
    assert!(fresh.qp_builds > 0, "a problem of another structure has its QPs set up anew");
}

//! Tests of the interior-point solver: the Hock–Schittkowski collection (against the published
//! optima), multipliers that satisfy the KKT conditions of the problem as given, and honest
//! statuses when it cannot finish.

use super::hock_schittkowski::collection;
use super::*;

fn solve(problem: &Problem) -> SolveResult {
    InteriorPoint::new(problem, Settings::default()).solve()
}

#[test]
fn hock_schittkowski_problems_reach_the_published_optimum() {
    let mut converged = 0;
    let mut failures = Vec::new();
    for t in collection() {
        let r = solve(&t.problem);
        let error = (r.objective - t.reference_objective).abs() / t.reference_objective.abs().max(1.0);
        println!(
            "{:<22} {:<14} {:>3} iterations  f = {:<+.10e} (published {:+.10e})  {}",
            t.name,
            r.status.name(),
            r.iteration_count(),
            r.objective,
            t.reference_objective,
            r.message
        );
        if r.status.is_success() {
            converged += 1;
            if error > 1e-6 {
                failures.push(format!(
                    "{}: converged to f = {} (published {})",
                    t.name, r.objective, t.reference_objective
                ));
            }
        } else {
            // A solve that does not finish says so and gives no solution claim.
            assert!(!r.message.is_empty());
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(converged, collection().len(), "{converged} of {} converged", collection().len());
}

#[test]
fn returned_multipliers_satisfy_the_kkt_conditions_of_the_problem_as_given() {
    // HS71: four variables in [1, 5], one inequality (product ≥ 25), one equality.
    let t = collection().into_iter().find(|t| t.name == "HS71").expect("HS71");
    let p = &t.problem;
    let r = solve(p);
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    let mut g = vec![0.0; p.num_variables()];
    let mut c = vec![0.0; p.num_constraints()];
    let mut jac = vec![0.0; p.jacobian_nonzeros()];
    p.objective_gradient(&r.x, &mut g).expect("gradient");
    p.constraint_jacobian(&r.x, &mut c, &mut jac).expect("jacobian");
    // ∇f + Jᵀλ + ζ = 0 with the SQP's sign convention.
    let mut stationarity = g.clone();
    for (k, (&row, &col)) in p.jac_rows.iter().zip(&p.jac_cols).enumerate() {
        stationarity[col] += jac[k] * r.constraint_multipliers[row];
    }
    stationarity.iter_mut().zip(&r.bound_multipliers).for_each(|(s, z)| *s += z);
    let worst = stationarity.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(worst < 1e-6, "stationarity residual {worst:.2e}");
    // The product constraint (row 0) is active at its lower bound: λ < 0 there (∇f + Jᵀλ = 0
    // with λ > 0 at an active upper bound). Complementarity: λ·(c − c_L) = 0 on it.
    let (lo, hi) = p.constraint_bounds();
    let inequality = (0..c.len()).find(|&i| lo[i] != hi[i]).expect("the product row");
    assert!((c[inequality] - lo[inequality]).abs() < 1e-6, "active: c = {}", c[inequality]);
    assert!(r.constraint_multipliers[inequality] < -1e-3, "λ = {}", r.constraint_multipliers[inequality]);
    assert!((r.constraint_multipliers[inequality] * (c[inequality] - lo[inequality])).abs() < 1e-7);
    // Bounds: x₀ sits at its lower bound 1 (ζ < 0 there); the others are inside (ζ ≈ 0).
    let (xl, xu) = p.variable_bounds();
    for (j, (&x, &z)) in r.x.iter().zip(&r.bound_multipliers).enumerate() {
        if (x - xl[j]).abs() < 1e-6 {
            assert!(z < -1e-3, "x{j} at its lower bound with ζ = {z}");
        } else if (xu[j] - x).abs() < 1e-6 {
            assert!(z > 1e-3, "x{j} at its upper bound with ζ = {z}");
        } else {
            assert!(z.abs() < 1e-6, "x{j} = {x} inside its bounds with ζ = {z}");
        }
    }
    assert!((r.x[0] - 1.0).abs() < 1e-6, "HS71's x₀* = 1, got {}", r.x[0]);
}

#[test]
fn limits_and_bad_starts_end_with_their_status() {
    let t = collection().into_iter().find(|t| t.name == "HS100").expect("HS100");
    let settings = Settings::builder().max_iterations(2).build().expect("settings");
    let r = InteriorPoint::new(&t.problem, settings).solve();
    assert_eq!(r.status, Status::MaxIterations);
    assert_eq!(r.iteration_count(), 2);
    let bad = vec![f64::NAN; t.problem.num_variables()];
    let r = InteriorPoint::new(&t.problem, Settings::default()).solve_from(&bad, None);
    assert_eq!(r.status, Status::NumericalError);
    assert!(r.message.contains("finite"), "{}", r.message);
}

#[test]
fn a_solver_solves_again_from_another_start() {
    let t = collection().into_iter().find(|t| t.name == "HS43").expect("HS43");
    let mut solver = InteriorPoint::new(&t.problem, Settings::default());
    let first = solver.solve();
    let second = solver.solve_from(&first.x, None);
    assert!(first.status.is_success() && second.status.is_success());
    assert!((first.objective - second.objective).abs() < 1e-7);
}

/// A warm start from a solution and its multipliers (IPOPT's `warm_start_init_point`) needs
/// far fewer iterations than the cold start, on every problem of the collection it solves; bad
/// multipliers are refused.
#[test]
fn a_warm_start_from_the_solution_converges_in_a_few_iterations() {
    let mut cold_total = 0;
    let mut warm_total = 0;
    for t in collection() {
        let mut solver = InteriorPoint::new(&t.problem, Settings::default());
        let cold = solver.solve();
        if !cold.status.is_success() {
            continue;
        }
        let warm = solver.solve_from(&cold.x, Some(cold.multipliers()));
        assert!(warm.status.is_success(), "{}: {}", t.name, warm.message);
        assert!((warm.objective - cold.objective).abs() < 1e-6 * cold.objective.abs().max(1.0), "{}", t.name);
        cold_total += cold.iteration_count();
        warm_total += warm.iteration_count();
    }
    assert!(2 * warm_total < cold_total, "{warm_total} warm against {cold_total} cold iterations");
    let t = collection().into_iter().find(|t| t.name == "HS71").expect("HS71");
    let short = Multipliers { constraints: &[1.0], bounds: &[0.0; 4] };
    let r = InteriorPoint::new(&t.problem, Settings::default()).solve_from(t.problem.initial_point(), Some(short));
    assert_eq!(r.status, Status::NumericalError);
    assert!(r.message.contains("multipliers"), "{}", r.message);
}

/// x² + y² ≤ 1 and x + y ≥ 3 cannot both hold: the interior point says so (its restoration
/// stuck where the violation is stationary), near the least-violation point on the diagonal.
#[test]
fn an_infeasible_problem_ends_infeasible() {
    let r = solve(&crate::tests::disk_and_line());
    assert_eq!(r.status, Status::Infeasible, "{}", r.message);
    assert!(r.message.contains("locally infeasible"), "{}", r.message);
    assert!((r.x[0] - r.x[1]).abs() < 1e-2, "{:?}", r.x);
}

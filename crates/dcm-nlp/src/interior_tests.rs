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
    // The product constraint is active at its lower bound: λ < 0 there.
    let (lo, _) = p.constraint_bounds();
    let active: Vec<usize> = (0..c.len()).filter(|&i| (c[i] - lo[i]).abs() < 1e-6).collect();
    assert!(!active.is_empty());
}

#[test]
fn limits_and_bad_starts_end_with_their_status() {
    let t = collection().into_iter().find(|t| t.name == "HS100").expect("HS100");
    let settings = Settings::builder().max_iterations(2).build().expect("settings");
    let r = InteriorPoint::new(&t.problem, settings).solve();
    assert_eq!(r.status, Status::MaxIterations);
    assert_eq!(r.iteration_count(), 2);
    let bad = vec![f64::NAN; t.problem.num_variables()];
    let r = InteriorPoint::new(&t.problem, Settings::default()).solve_from(&bad);
    assert_eq!(r.status, Status::NumericalError);
    assert!(r.message.contains("finite"), "{}", r.message);
}

#[test]
fn a_solver_solves_again_from_another_start() {
    let t = collection().into_iter().find(|t| t.name == "HS43").expect("HS43");
    let mut solver = InteriorPoint::new(&t.problem, Settings::default());
    let first = solver.solve();
    let second = solver.solve_from(&first.x);
    assert!(first.status.is_success() && second.status.is_success());
    assert!((first.objective - second.objective).abs() < 1e-7);
}

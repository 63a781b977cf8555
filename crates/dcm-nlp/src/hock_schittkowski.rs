//! Test problems: constrained problems of the Hock–Schittkowski collection (W. Hock and
//! K. Schittkowski, *Test Examples for Nonlinear Programming Codes*, 1981) and a constrained
//! Rosenbrock function, each with its standard start point and published optimum. Used by the
//! SQP tests and by `dcm bench nlp`. The constrained Rosenbrock is the "Rosenbrock function
//! constrained to a disk" of the standard test-function lists.

use super::problem::{Problem, ProblemBuilder};
use crate::residual;

/// A test problem with its published optimum.
pub struct TestProblem {
    /// Name, e.g. `HS71`.
    pub name: &'static str,
    /// The problem (its initial point is the collection's standard start point).
    pub problem: Problem,
    /// The published optimal objective.
    pub reference_objective: f64,
    /// The published optimal point, where the collection gives one.
    pub reference_x: Option<Vec<f64>>,
}

const INF: f64 = f64::INFINITY;

/// Builds a problem from bounds and a start point and a closure adding its blocks.
fn problem(lower: &[f64], upper: &[f64], x0: &[f64], blocks: impl FnOnce(&mut ProblemBuilder, &[usize])) -> Problem {
    let mut b = ProblemBuilder::new();
    let x = b.add_variables("x", lower, upper, x0).indices();
    blocks(&mut b, &x);
    b.build().expect("test problems are well formed")
}

fn free(n: usize) -> (Vec<f64>, Vec<f64>) {
    (vec![-INF; n], vec![INF; n])
}

// HS6
residual!(Hs6Cost, |x| [(-x[0] + 1.0).powi(2)]);
residual!(Hs6Con, |x| [(x[1] - x[0].powi(2)) * 10.0]);
// HS7
residual!(Hs7Cost, |x| [(x[0].powi(2) + 1.0).ln() - x[1]]);
residual!(Hs7Con, |x| [(x[0].powi(2) + 1.0).powi(2) + x[1].powi(2) - 4.0]);
// HS10
residual!(linear Hs10Cost, |x| [x[0] - x[1]]);
residual!(Hs10Con, |x| [x[0].powi(2) * -3.0 + x[0] * x[1] * 2.0 - x[1].powi(2) + 1.0]);
// HS11
residual!(Hs11Cost, |x| [(x[0] - 5.0).powi(2) + x[1].powi(2) - 25.0]);
residual!(Hs11Con, |x| [-x[0].powi(2) + x[1]]);
// HS12
residual!(Hs12Cost, |x| [x[0].powi(2) * 0.5 + x[1].powi(2) - x[0] * x[1] - x[0] * 7.0 - x[1] * 7.0]);
residual!(Hs12Con, |x| [-x[0].powi(2) * 4.0 - x[1].powi(2) + 25.0]);
// HS14
residual!(Hs14Cost, |x| [(x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2)]);
residual!(linear Hs14Eq, |x| [x[0] - x[1] * 2.0 + 1.0]);
residual!(Hs14Ineq, |x| [-x[0].powi(2) * 0.25 - x[1].powi(2) + 1.0]);
// HS21
residual!(Hs21Cost, |x| [x[0].powi(2) * 0.01 + x[1].powi(2) - 100.0]);
residual!(linear Hs21Con, |x| [x[0] * 10.0 - x[1] - 10.0]);
// HS27
residual!(Hs27Cost, |x| [(x[0] - 1.0).powi(2) * 0.01 + (x[1] - x[0].powi(2)).powi(2)]);
residual!(Hs27Con, |x| [x[0] + x[1].powi(2) + 1.0]);
// HS28
residual!(Hs28Cost, |x| [(x[0] + x[1]).powi(2) + (x[1] + x[2]).powi(2)]);
residual!(linear Hs28Con, |x| [x[0] + x[1] * 2.0 + x[2] * 3.0]);
// HS35
residual!(Hs35Cost, |x| [-x[0] * 8.0 - x[1] * 6.0 - x[2] * 4.0
    + 9.0
    + x[0].powi(2) * 2.0
    + x[1].powi(2) * 2.0
    + x[2].powi(2)
    + x[0] * x[1] * 2.0
    + x[0] * x[2] * 2.0]);
residual!(linear Hs35Con, |x| [-x[0] - x[1] - x[2] * 2.0 + 3.0]);
// HS39
residual!(linear Hs39Cost, |x| [-x[0]]);
residual!(Hs39Con, |x| [x[1] - x[0].powi(3) - x[2].powi(2), x[0].powi(2) - x[1] - x[3].powi(2)]);
// HS40
residual!(Hs40Cost, |x| [-(x[0] * x[1] * x[2] * x[3])]);
residual!(Hs40Con, |x| [x[0].powi(3) + x[1].powi(2) - 1.0, x[0].powi(2) * x[3] - x[2], x[3].powi(2) - x[1]]);
// HS42
residual!(Hs42Cost, |x| [(x[0] - 1.0).powi(2) + (x[1] - 2.0).powi(2) + (x[2] - 3.0).powi(2) + (x[3] - 4.0).powi(2)]);
residual!(linear Hs42Lin, |x| [x[0]]);
residual!(Hs42Circle, |x| [x[0].powi(2) + x[1].powi(2)]);
// HS43 (Rosen–Suzuki)
residual!(Hs43Cost, |x| [x[0].powi(2) + x[1].powi(2) + x[2].powi(2) * 2.0 + x[3].powi(2)
    - x[0] * 5.0
    - x[1] * 5.0
    - x[2] * 21.0
    + x[3] * 7.0]);
residual!(Hs43Con, |x| [
    -x[0].powi(2) - x[1].powi(2) - x[2].powi(2) - x[3].powi(2) - x[0] + x[1] - x[2] + x[3] + 8.0,
    -x[0].powi(2) - x[1].powi(2) * 2.0 - x[2].powi(2) - x[3].powi(2) * 2.0 + x[0] + x[3] + 10.0,
    -x[0].powi(2) * 2.0 - x[1].powi(2) - x[2].powi(2) - x[0] * 2.0 + x[1] + x[3] + 5.0,
]);
// HS48
residual!(Hs48Cost, |x| [(x[0] - 1.0).powi(2) + (x[1] - x[2]).powi(2) + (x[3] - x[4]).powi(2)]);
residual!(linear Hs48Con, |x| [x[0] + x[1] + x[2] + x[3] + x[4], x[2] - (x[3] + x[4]) * 2.0]);
// HS65
residual!(Hs65Cost, |x| [(x[0] - x[1]).powi(2) + (x[0] + x[1] - 10.0).powi(2) * (1.0 / 9.0) + (x[2] - 5.0).powi(2)]);
residual!(Hs65Con, |x| [-x[0].powi(2) - x[1].powi(2) - x[2].powi(2) + 48.0]);
// HS71
residual!(Hs71Cost, |x| [x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]]);
residual!(Hs71Product, |x| [x[0] * x[1] * x[2] * x[3]]);
residual!(Hs71Sphere, |x| [x[0].powi(2) + x[1].powi(2) + x[2].powi(2) + x[3].powi(2)]);
// HS76
residual!(Hs76Cost, |x| [x[0].powi(2) + x[1].powi(2) * 0.5 + x[2].powi(2) + x[3].powi(2) * 0.5 - x[0] * x[2]
    + x[2] * x[3]
    - x[0]
    - x[1] * 3.0
    + x[2]
    - x[3]]);
residual!(linear Hs76Con, |x| [
    x[0] + x[1] * 2.0 + x[2] + x[3],
    x[0] * 3.0 + x[1] + x[2] * 2.0 - x[3],
    x[1] + x[2] * 4.0,
]);
// HS78
residual!(Hs78Cost, |x| [x[0] * x[1] * x[2] * x[3] * x[4]]);
residual!(Hs78Con, |x| [
    x[0].powi(2) + x[1].powi(2) + x[2].powi(2) + x[3].powi(2) + x[4].powi(2) - 10.0,
    x[1] * x[2] - x[3] * x[4] * 5.0,
    x[0].powi(3) + x[1].powi(3) + 1.0,
]);
// HS100
residual!(Hs100Cost, |x| [(x[0] - 10.0).powi(2)
    + (x[1] - 12.0).powi(2) * 5.0
    + x[2].powi(4)
    + (x[3] - 11.0).powi(2) * 3.0
    + x[4].powi(6) * 10.0
    + x[5].powi(2) * 7.0
    + x[6].powi(4)
    - x[5] * x[6] * 4.0
    - x[5] * 10.0
    - x[6] * 8.0]);
residual!(Hs100Con, |x| [
    -x[0].powi(2) * 2.0 - x[1].powi(4) * 3.0 - x[2] - x[3].powi(2) * 4.0 - x[4] * 5.0 + 127.0,
    -x[0] * 7.0 - x[1] * 3.0 - x[2].powi(2) * 10.0 - x[3] + x[4] + 282.0,
    -x[0] * 23.0 - x[1].powi(2) - x[5].powi(2) * 6.0 + x[6] * 8.0 + 196.0,
    x[0].powi(2) * -4.0 - x[1].powi(2) + x[0] * x[1] * 3.0 - x[2].powi(2) * 2.0 - x[5] * 5.0 + x[6] * 11.0,
]);
// Rosenbrock constrained to a disk.
residual!(RosenbrockCost, |x| [(-x[0] + 1.0).powi(2) + (x[1] - x[0].powi(2)).powi(2) * 100.0]);
residual!(RosenbrockDisk, |x| [x[0].powi(2) + x[1].powi(2)]);

/// The collection, each problem at its standard start point.
pub fn collection() -> Vec<TestProblem> {
    let mut all = Vec::new();
    two_variables(&mut all);
    three_and_four_variables(&mut all);
    five_or_more_variables(&mut all);
    all
}

/// HS6–HS21.
fn two_variables(all: &mut Vec<TestProblem>) {
    let sqrt7 = 7f64.sqrt();
    let mut add = |name, problem, reference_objective, reference_x: Option<Vec<f64>>| {
        all.push(TestProblem { name, problem, reference_objective, reference_x });
    };
    let (l2, u2) = free(2);
    add(
        "HS6",
        problem(&l2, &u2, &[-1.2, 1.0], |b, x| {
            b.add_cost("hs6/cost", x, Hs6Cost);
            b.add_equality("hs6/parabola", x, &[0.0], Hs6Con);
        }),
        0.0,
        Some(vec![1.0, 1.0]),
    );
    add(
        "HS7",
        problem(&l2, &u2, &[2.0, 2.0], |b, x| {
            b.add_cost("hs7/cost", x, Hs7Cost);
            b.add_equality("hs7/curve", x, &[0.0], Hs7Con);
        }),
        -3f64.sqrt(),
        Some(vec![0.0, 3f64.sqrt()]),
    );
    add(
        "HS10",
        problem(&l2, &u2, &[-10.0, 10.0], |b, x| {
            b.add_cost("hs10/cost", x, Hs10Cost);
            b.add_constraint("hs10/ellipse", x, &[0.0], &[INF], Hs10Con);
        }),
        -1.0,
        Some(vec![0.0, 1.0]),
    );
    add(
        "HS11",
        problem(&l2, &u2, &[4.9, 0.1], |b, x| {
            b.add_cost("hs11/cost", x, Hs11Cost);
            b.add_constraint("hs11/parabola", x, &[0.0], &[INF], Hs11Con);
        }),
        -8.498464223,
        Some(vec![1.234779383, 1.524703625]),
    );
    add(
        "HS12",
        problem(&l2, &u2, &[0.0, 0.0], |b, x| {
            b.add_cost("hs12/cost", x, Hs12Cost);
            b.add_constraint("hs12/ellipse", x, &[0.0], &[INF], Hs12Con);
        }),
        -30.0,
        Some(vec![2.0, 3.0]),
    );
    add(
        "HS14",
        problem(&l2, &u2, &[2.0, 2.0], |b, x| {
            b.add_cost("hs14/cost", x, Hs14Cost);
            b.add_equality("hs14/line", x, &[0.0], Hs14Eq);
            b.add_constraint("hs14/ellipse", x, &[0.0], &[INF], Hs14Ineq);
        }),
        9.0 - 2.875 * sqrt7,
        Some(vec![0.5 * (sqrt7 - 1.0), 0.25 * (sqrt7 + 1.0)]),
    );
    add(
        "HS21",
        problem(&[2.0, -50.0], &[50.0, 50.0], &[-1.0, -1.0], |b, x| {
            b.add_cost("hs21/cost", x, Hs21Cost);
            b.add_constraint("hs21/line", x, &[0.0], &[INF], Hs21Con);
        }),
        -99.96,
        Some(vec![2.0, 0.0]),
    );
}

/// HS27–HS43.
fn three_and_four_variables(all: &mut Vec<TestProblem>) {
    let mut add = |name, problem, reference_objective, reference_x: Option<Vec<f64>>| {
        all.push(TestProblem { name, problem, reference_objective, reference_x });
    };
    let (l3, u3) = free(3);
    add(
        "HS27",
        problem(&l3, &u3, &[2.0, 2.0, 2.0], |b, x| {
            b.add_cost("hs27/cost", x, Hs27Cost);
            b.add_equality("hs27/surface", &[x[0], x[2]], &[0.0], Hs27Con);
        }),
        0.04,
        Some(vec![-1.0, 1.0, 0.0]),
    );
    add(
        "HS28",
        problem(&l3, &u3, &[-4.0, 1.0, 1.0], |b, x| {
            b.add_cost("hs28/cost", x, Hs28Cost);
            b.add_equality("hs28/plane", x, &[1.0], Hs28Con);
        }),
        0.0,
        Some(vec![0.5, -0.5, 0.5]),
    );
    add(
        "HS35",
        problem(&[0.0; 3], &[INF; 3], &[0.5, 0.5, 0.5], |b, x| {
            b.add_cost("hs35/cost", x, Hs35Cost);
            b.add_constraint("hs35/plane", x, &[0.0], &[INF], Hs35Con);
        }),
        1.0 / 9.0,
        Some(vec![4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0]),
    );
    let (l4, u4) = free(4);
    add(
        "HS39",
        problem(&l4, &u4, &[2.0; 4], |b, x| {
            b.add_cost("hs39/cost", &[x[0]], Hs39Cost);
            b.add_equality("hs39/curves", x, &[0.0, 0.0], Hs39Con);
        }),
        -1.0,
        Some(vec![1.0, 1.0, 0.0, 0.0]),
    );
    add(
        "HS40",
        problem(&l4, &u4, &[0.8; 4], |b, x| {
            b.add_cost("hs40/cost", x, Hs40Cost);
            b.add_equality("hs40/curves", x, &[0.0, 0.0, 0.0], Hs40Con);
        }),
        -0.25,
        Some(vec![2f64.powf(-1.0 / 3.0), 2f64.powf(-0.5), 2f64.powf(-11.0 / 12.0), 2f64.powf(-0.25)]),
    );
    add(
        "HS42",
        problem(&l4, &u4, &[1.0; 4], |b, x| {
            b.add_cost("hs42/cost", x, Hs42Cost);
            b.add_equality("hs42/x1", &[x[0]], &[2.0], Hs42Lin);
            b.add_equality("hs42/circle", &[x[2], x[3]], &[2.0], Hs42Circle);
        }),
        28.0 - 10.0 * 2f64.sqrt(),
        Some(vec![2.0, 2.0, 0.6 * 2f64.sqrt(), 0.8 * 2f64.sqrt()]),
    );
    add(
        "HS43",
        problem(&l4, &u4, &[0.0; 4], |b, x| {
            b.add_cost("hs43/cost", x, Hs43Cost);
            b.add_constraint("hs43/balls", x, &[0.0; 3], &[INF; 3], Hs43Con);
        }),
        -44.0,
        Some(vec![0.0, 1.0, 2.0, -1.0]),
    );
}

/// HS48–HS100 and Rosenbrock on a disk.
fn five_or_more_variables(all: &mut Vec<TestProblem>) {
    let mut add = |name, problem, reference_objective, reference_x: Option<Vec<f64>>| {
        all.push(TestProblem { name, problem, reference_objective, reference_x });
    };
    let (l5, u5) = free(5);
    add(
        "HS48",
        problem(&l5, &u5, &[3.0, 5.0, -3.0, 2.0, -2.0], |b, x| {
            b.add_cost("hs48/cost", x, Hs48Cost);
            b.add_equality("hs48/planes", x, &[5.0, -3.0], Hs48Con);
        }),
        0.0,
        Some(vec![1.0; 5]),
    );
    add(
        "HS65",
        problem(&[-4.5, -4.5, -5.0], &[4.5, 4.5, 5.0], &[-5.0, 5.0, 0.0], |b, x| {
            b.add_cost("hs65/cost", x, Hs65Cost);
            b.add_constraint("hs65/ball", x, &[0.0], &[INF], Hs65Con);
        }),
        0.9535288567,
        Some(vec![3.650461821, 3.65046168, 4.6204170507]),
    );
    add(
        "HS71",
        problem(&[1.0; 4], &[5.0; 4], &[1.0, 5.0, 5.0, 1.0], |b, x| {
            b.add_cost("hs71/cost", x, Hs71Cost);
            b.add_constraint("hs71/product", x, &[25.0], &[INF], Hs71Product);
            b.add_equality("hs71/sphere", x, &[40.0], Hs71Sphere);
        }),
        17.0140173,
        Some(vec![1.0, 4.7429994, 3.8211503, 1.3794082]),
    );
    add(
        "HS76",
        problem(&[0.0; 4], &[INF; 4], &[0.5; 4], |b, x| {
            b.add_cost("hs76/cost", x, Hs76Cost);
            b.add_constraint("hs76/planes", x, &[-INF, -INF, 1.5], &[5.0, 4.0, INF], Hs76Con);
        }),
        -4.681818181,
        Some(vec![0.2727273, 2.090909, -0.26e-10, 0.5454545]),
    );
    add(
        "HS78",
        problem(&l5, &u5, &[-2.0, 1.5, 2.0, -1.0, -1.0], |b, x| {
            b.add_cost("hs78/cost", x, Hs78Cost);
            b.add_equality("hs78/surfaces", x, &[0.0; 3], Hs78Con);
        }),
        -2.91970041,
        Some(vec![-1.717143, 1.595709, 1.827247, -0.7636413, -0.7636450]),
    );
    let (l7, u7) = free(7);
    add(
        "HS100",
        problem(&l7, &u7, &[1.0, 2.0, 0.0, 4.0, 0.0, 1.0, 1.0], |b, x| {
            b.add_cost("hs100/cost", x, Hs100Cost);
            b.add_constraint("hs100/constraints", x, &[0.0; 4], &[INF; 4], Hs100Con);
        }),
        680.6300573,
        Some(vec![2.330499, 1.951372, -0.4775414, 4.365726, -0.6244870, 1.038131, 1.594227]),
    );
    // The Rosenbrock function on the disk x² + y² ≤ 2 (minimum f(1, 1) = 0, on the disk's
    // edge), from the classic Rosenbrock start (−1.2, 1), which lies outside the disk.
    add(
        "Rosenbrock-disk",
        problem(&[-1.5, -1.5], &[1.5, 1.5], &[-1.2, 1.0], |b, x| {
            b.add_cost("rosenbrock/cost", x, RosenbrockCost);
            b.add_constraint("rosenbrock/disk", x, &[-INF], &[2.0], RosenbrockDisk);
        }),
        0.0,
        Some(vec![1.0, 1.0]),
    );
}

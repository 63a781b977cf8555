#!/usr/bin/env python3
"""CasADi + IPOPT baseline of `dcm bench holm`.

Builds, for each group of a task file written by `dcm bench holm --export-tasks`
(`crates/dcm-bench/src/holm_export.rs`), the same NLP as the phase-based
transcription of `crates/dcm-core/src/transcription/mod.rs` (`Segment::new`): the same
variables in the same order, the same bounds, constraint rows, cost terms and initial
point (`Seed::Rest`). The goal pose is a parameter, so one solver serves every goal of a
group and only the IPOPT solves are timed.

Usage: python holm_casadi.py TASKS.json [--check]

Prints one JSON object on stdout:
    {"groups": [{"primitive", "object_name", "variables", "constraints",
                 "results": [{"success", "iterations", "solve_ms", "objective"}, ...]}]}
With --check, also prints each group's variable and constraint-row counts to stderr.
"""

import argparse
import json
import math
import sys
import time

import casadi as ca

TAU = 2.0 * math.pi
INF = math.inf

# The settings `dcm bench holm` solves with (its interior point): `Settings::default()` (tolerance 1e-8,
# acceptable tolerance 1e-6) with the bench's iteration limit (`HolmOptions::default()`).
IPOPT_OPTIONS = {
    "ipopt.tol": 1e-8,
    "ipopt.acceptable_tol": 1e-6,
    "ipopt.max_iter": 500,
    "ipopt.linear_solver": "mumps",
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
}
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


# --- Geometry, friction and partner (geometry/spline.rs, friction.rs, model/partner.rs) ---


class PolarSpline:
    """`PolarSpline`: the closed periodic cubic spline r(β) of the object's boundary."""

    def __init__(self, data):
        self.knots = data["knots"]
        self.coefficients = data["coefficients"]
        self.max_radius = data["max_radius"]

    def _segment_data(self, wrapped):
        """The knot angle and `[c0, c1, c2, c3]` of the segment holding `wrapped`.

        Mirrors `partition_point(|b| b <= w) - 1` (saturating): the last knot at or before
        the angle, the first segment when none is. The selection is piecewise constant in
        β, so it adds nothing to the derivatives, as in the Rust code.
        """
        knot = ca.SX(self.knots[0])
        coefficients = [ca.SX(c) for c in self.coefficients[0]]
        for k in range(1, len(self.knots)):
            reached = self.knots[k] <= wrapped
            knot = ca.if_else(reached, self.knots[k], knot)
            coefficients = [ca.if_else(reached, c, previous) for c, previous in zip(self.coefficients[k], coefficients)]
        return knot, coefficients

    def radius_derivatives(self, beta):
        """`PolarSpline::radius_derivatives` without the second derivative (unused here):
        `r` and `dr/dβ` at any real β, wrapped into the period starting at the first knot."""
        period = ca.floor((beta - self.knots[0]) / TAU)
        wrapped = beta - period * TAU
        knot, (c0, c1, c2, c3) = self._segment_data(wrapped)
        s = wrapped - knot
        r = ((s * c3 + c2) * s + c1) * s + c0
        dr = (s * (3.0 * c3) + 2.0 * c2) * s + c1
        return r, dr

    def radius(self, beta):
        """`PolarSpline::radius`."""
        return self.radius_derivatives(beta)[0]

    def radius_value(self, beta):
        """`PolarSpline::radius` at a number (for bounds and initial values)."""
        return float(ca.evalf(self.radius(ca.SX(beta))))

    def point(self, beta):
        """`PolarSpline::point`: the surface point in the object frame."""
        return scale(polar(beta), self.radius(beta))

    def boundary(self, beta):
        """`PolarSpline::boundary`, the point and outward normal the transcription reads."""
        r, dr = self.radius_derivatives(beta)
        u = polar(beta)
        u_perp = (-u[1], u[0])
        point = scale(u, r)
        d_point = (u[0] * dr + u_perp[0] * r, u[1] * dr + u_perp[1] * r)
        speed = ca.sqrt(d_point[0] * d_point[0] + d_point[1] * d_point[1])
        tangent = scale(d_point, 1.0 / speed)
        normal = (tangent[1], -tangent[0])
        return point, normal


def polar(angle):
    """`Vec2::polar`."""
    return (ca.cos(angle), ca.sin(angle))


def scale(v, k):
    """`Vec2::scale`."""
    return (v[0] * k, v[1] * k)


def rotated(v, angle):
    """`Vec2::rotated` (counter-clockwise)."""
    s, c = ca.sin(angle), ca.cos(angle)
    return (v[0] * c - v[1] * s, v[0] * s + v[1] * c)


def friction_force(mu, normal, a1, a2):
    """`FrictionCone::force`: `a₁·v₁ + a₂·v₂` over the cone's edges, the inward normal
    turned by ±atan(μ)."""
    inward = (-normal[0], -normal[1])
    c = 1.0 / math.sqrt(1.0 + mu * mu)
    s = mu * c

    def turn(sign):
        return (inward[0] * c - inward[1] * (s * sign), inward[0] * (s * sign) + inward[1] * c)

    v1, v2 = turn(1.0), turn(-1.0)
    return (v1[0] * a1 + v2[0] * a2, v1[1] * a1 + v2[1] * a2)


def partner_wrench(partner, goal, pose, velocity):
    """`PartnerParams::wrench`: `K ⊙ (y* − y) + D ⊙ (ẏ* − ẏ)`."""
    k, d, goal_velocity = partner["stiffness"], partner["damping"], partner["goal_velocity"]
    return [(-pose[i] + goal[i]) * k[i] + (-velocity[i] + goal_velocity[i]) * d[i] for i in range(3)]


# --- Residual blocks (transcription/blocks.rs) ---


def object_integration(duration, intervals, yi, vi, ai, yj, vj, aj):
    """`ObjectIntegration`: pose and velocity steps over one interval, exact for an
    acceleration linear in time (6 rows)."""
    h = duration / intervals
    half_h = 0.5 * h
    positions = [yj[d] - yi[d] - h * vi[d] - h * h / 6.0 * (2.0 * ai[d] + aj[d]) for d in range(3)]
    velocities = [vj[d] - vi[d] - half_h * (ai[d] + aj[d]) for d in range(3)]
    return positions + velocities


def free_integration(duration, intervals, qi, qj):
    """`FreeIntegration`: trapezoidal steps of a free end-effector's (β, ρ) (2 rows)."""
    half_h = duration * (0.5 / intervals)
    return [qj[d] - qi[d] - half_h * (qi[2 + d] + qj[2 + d]) for d in range(2)]


def dynamics(seg, spline, phi, acceleration, position, velocity, contacts, goal):
    """`Dynamics`: Newton–Euler rows with the vertex-form contact forces and the partner's
    wrench (3 rows). `contacts` holds `(β, a₁, a₂)` per end-effector in contact."""
    s, c = ca.sin(phi), ca.cos(phi)
    fx, fz, torque = ca.SX(0.0), ca.SX(0.0), ca.SX(0.0)
    for beta, a1, a2 in contacts:
        point, normal = spline.boundary(beta)
        f = friction_force(seg["friction"], normal, a1, a2)
        # The torque about the centre of mass is the same in the object and world frames.
        torque += point[0] * f[1] - point[1] * f[0]
        fx += f[0] * c - f[1] * s
        fz += f[0] * s + f[1] * c
    if seg["partner"] is not None:
        w = partner_wrench(seg["partner"], goal, [position[0], position[1], phi], velocity)
        fx += w[0]
        fz += w[1]
        torque += w[2]
    return [
        acceleration[0] * seg["mass"] - fx,
        (acceleration[1] + seg["gravity"]) * seg["mass"] - fz,
        acceleration[2] * seg["inertia"] - torque,
    ]


def workspace_position(spline, pose, beta, rho):
    """`WorkspacePosition`: the end-effector's world position (2 rows); on the surface when
    `rho` is None (in contact), at polar (β, ρ) otherwise."""
    local = spline.point(beta) if rho is None else scale(polar(beta), rho)
    w = rotated(local, pose[2])
    return [pose[0] + w[0], pose[1] + w[1]]


def clearance(spline, beta, rho):
    """`Clearance`: `ρ − r(β)` (1 row)."""
    return [rho - spline.radius(beta)]


def junction(spline, beta_free, rho_free, beta_contact):
    """`Junction`: the free end-effector is at the contact point (2 rows)."""
    return [beta_free - beta_contact, rho_free - spline.radius(beta_contact)]


def total_time(durations):
    """`TotalTime`: `Σ T_p` (1 row)."""
    total = ca.SX(0.0)
    for t in durations:
        total += t
    return [total]


def goal_cost(weights, goal, pose, velocity):
    """`GoalCost`: `w_p ‖Δxz‖² + w_φ Δφ² + w_v ‖Δẏ‖²` of the final state."""
    d = [pose[i] - goal[i] for i in range(3)] + [velocity[i] - goal[3 + i] for i in range(3)]
    return (
        (d[0] ** 2 + d[1] ** 2) * weights["goal_position"]
        + d[2] ** 2 * weights["goal_angle"]
        + (d[3] ** 2 + d[4] ** 2 + d[5] ** 2) * weights["goal_velocity"]
    )


def path_cost(weights, ui, uj):
    """`PathCost`: `Σ w_d (u_j,d − u_i,d)²` between consecutive knots."""
    total = ca.SX(0.0)
    for d, w in enumerate(weights):
        total += (uj[d] - ui[d]) ** 2 * w
    return total


def force_cost(weight, a):
    """`ForceCost`: `w (a₁² + a₂²)`."""
    return (a[0] ** 2 + a[1] ** 2) * weight


# --- Assembly (nlp/problem.rs, transcription/mod.rs) ---


class ProblemBuilder:
    """`ProblemBuilder`: variable sets with bounds and initial values, constraint rows
    `lower ≤ g(x) ≤ upper`, and cost terms summed into the objective."""

    def __init__(self):
        self.variables, self.lower, self.upper, self.initial = [], [], [], []
        self.rows, self.row_lower, self.row_upper = [], [], []
        self.cost = ca.SX(0.0)

    def add_variables(self, name, lower, upper, initial):
        symbols = ca.SX.sym(name, len(lower))
        self.variables.append(symbols)
        self.lower += lower
        self.upper += upper
        self.initial += initial
        return [symbols[i] for i in range(len(lower))]

    def add_constraint(self, rows, lower, upper):
        self.rows += rows
        self.row_lower += lower
        self.row_upper += upper

    def add_equality(self, rows):
        self.add_constraint(rows, [0.0] * len(rows), [0.0] * len(rows))

    def add_cost(self, term):
        self.cost += term


def runs_of(row):
    """`runs_of`: maximal runs `(in_contact, first_phase, last_phase)` of equal contact state."""
    runs = []
    for p, contact in enumerate(row):
        if runs and runs[-1][0] == contact:
            runs[-1][2] = p
        else:
            runs.append([contact, p, p])
    return runs


def contact_at(runs, k):
    """`Layout::contact_at`: `(β, [a₁, a₂])` of the contact run holding knot `k`, if any."""
    for run in runs:
        if run["contact"] and run["knots"][0] <= k <= run["knots"][1]:
            return run["beta"], run["forces"][k - run["knots"][0]]
    return None


def free_at(runs, k):
    """`Layout::free_at`: `[β, ρ, β̇, ρ̇]` of the free run holding knot `k`, if any."""
    for run in runs:
        if not run["contact"] and run["knots"][0] <= k <= run["knots"][1]:
            return run["polar"][k - run["knots"][0]]
    return None


def add_end_effector_runs(b, seg, spline, e, n):
    """The variables of one end-effector's runs, as `Segment::new` adds them: per contact run
    one angle and two cone coefficients per knot, per free run `[β, ρ, β̇, ρ̇]` per knot."""
    start = seg["start"]["end_effectors"][e]
    margin = seg["free_margin"]
    r_bar = spline.max_radius
    # The Rust code calls this `last_beta`; it is the start angle for every run.
    last_beta = start["beta"]
    groups = runs_of(seg["structure"][e])
    runs = []
    for g, (contact, p0, p1) in enumerate(groups):
        k0, k1 = p0 * n, (p1 + 1) * n
        count = k1 - k0 + 1
        name = f"{seg['sides'][e]}_run{g}"
        if contact:
            if p0 == 0 and not start["contact"]:
                raise ValueError(f"the {seg['sides'][e]} end-effector starts free but is in contact in phase 0")
            fixed = p0 == 0
            lo, hi = (start["beta"], start["beta"]) if fixed else (-INF, INF)
            (beta,) = b.add_variables(f"{name}_beta", [lo], [hi], [last_beta])
            f_hi = [seg["max_force"]] * (2 * count)
            if seg["zero_force_at_switch"]:
                # Pre-contact: on the surface with no force where the contact is made or broken.
                if g > 0:
                    f_hi[0] = f_hi[1] = 0.0
                if g + 1 < len(groups):
                    f_hi[-2] = f_hi[-1] = 0.0
            a = b.add_variables(f"{name}_forces", [0.0] * (2 * count), f_hi, [0.0] * (2 * count))
            forces = [a[2 * i : 2 * i + 2] for i in range(count)]
            runs.append({"contact": True, "knots": (k0, k1), "beta": beta, "forces": forces})
        else:
            # A free run that starts the segment starts where the end-effector is: at its free
            # position, or at its contact point (a release at t = 0).
            if p0 == 0 and not start["contact"]:
                b0, rho0 = start["beta"], start["rho"]
            elif p0 == 0:
                b0, rho0 = start["beta"], spline.radius_value(start["beta"])
            else:
                b0, rho0 = last_beta, spline.radius_value(last_beta) + 2.0 * margin
            rate = seg["max_rate"]
            lo, hi, init = [], [], []
            for i in range(count):
                if i == 0 and p0 == 0:
                    lo += [b0, rho0, -rate, -rate]
                    hi += [b0, rho0, rate, rate]
                else:
                    lo += [-INF, 0.0, -rate, -rate]
                    hi += [INF, 10.0 * r_bar + 1.0, rate, rate]
                init += [b0, rho0, 0.0, 0.0]
            q = b.add_variables(f"{name}_polar", lo, hi, init)
            polar_knots = [q[4 * i : 4 * i + 4] for i in range(count)]
            runs.append({"contact": False, "knots": (k0, k1), "polar": polar_knots})
    return runs


def transcription(seg, goal):
    """`Segment::new` for a segment of the task file, with the goal pose `goal` (the
    segment's and the partner's). Returns the builder; its initial point is `Seed::Rest`'s."""
    b = ProblemBuilder()
    spline = PolarSpline(seg["spline"])
    n = seg["knots_per_phase"]
    rows = seg["structure"]
    k = len(rows)
    phases = len(rows[0])
    knots = phases * n + 1
    t = seg["time"]
    w = seg["weights"]
    r_bar = spline.max_radius

    # Phase durations: a phase with every end-effector in contact has the contact bound.
    lo_t = [t["min_phase"]] * phases
    hi_t = [t["max_contact_phase"] if all(r[p] for r in rows) else t["max_free_phase"] for p in range(phases)]
    t0 = [min(max(1.0, lo), hi) for lo, hi in zip(lo_t, hi_t)]
    durations = b.add_variables("durations", lo_t, hi_t, t0)

    # Object: pose, velocity, acceleration per knot, pose and velocity fixed at knot 0.
    def object_set(name, fixed, init, bound=INF):
        lo, hi = [-bound] * (3 * knots), [bound] * (3 * knots)
        if fixed is not None:
            lo[:3] = hi[:3] = fixed
        v = b.add_variables(name, lo, hi, list(init) * knots)
        return [v[3 * i : 3 * i + 3] for i in range(knots)]

    sp, sv = seg["start"]["pose"], seg["start"]["velocity"]
    pose = object_set("pose", sp, sp)
    velocity = object_set("velocity", sv, sv, seg["max_rate"])
    acceleration = object_set("acceleration", None, [0.0] * 3)

    runs = [add_end_effector_runs(b, seg, spline, e, n) for e in range(k)]

    def phase_of_interval(i):
        return min(i // n, phases - 1)

    for i in range(knots - 1):
        b.add_equality(
            object_integration(
                durations[phase_of_interval(i)], n,
                pose[i], velocity[i], acceleration[i], pose[i + 1], velocity[i + 1], acceleration[i + 1],
            )
        )
    for kk in range(knots):
        contacts = []
        for e in range(k):
            contact = contact_at(runs[e], kk)
            if contact is not None:
                beta, (a1, a2) = contact
                contacts.append((beta, a1, a2))
        b.add_equality(dynamics(seg, spline, pose[kk][2], acceleration[kk], pose[kk][:2], velocity[kk], contacts, goal))

    ws = seg["workspace"]
    for e in range(k):
        runs_e = runs[e]
        for g, run in enumerate(runs_e):
            if run["contact"]:
                continue
            k0, k1 = run["knots"]
            q = run["polar"]
            for i in range(k0, k1):
                b.add_equality(free_integration(durations[phase_of_interval(i)], n, q[i - k0], q[i + 1 - k0]))
                free_path = [w["free_path"] * r_bar * r_bar, w["free_path"]]
                b.add_cost(path_cost(free_path, q[i - k0][:2], q[i + 1 - k0][:2]))
            previous = runs_e[g - 1]["beta"] if g > 0 and runs_e[g - 1]["contact"] else None
            following = runs_e[g + 1]["beta"] if g + 1 < len(runs_e) and runs_e[g + 1]["contact"] else None
            for i, qk in enumerate(q):
                knot = k0 + i
                joined = previous if i == 0 else following if knot == k1 else None
                if joined is not None:
                    b.add_equality(junction(spline, qk[0], qk[1], joined))
                elif knot != 0:
                    # Knot 0 of a free start is fixed by its bounds.
                    b.add_constraint(clearance(spline, qk[0], qk[1]), [seg["free_margin"]], [INF])
        for kk in range(knots):
            # At a make or break knot the contact run's angle places the end-effector.
            contact, free = contact_at(runs_e, kk), free_at(runs_e, kk)
            if contact is not None:
                position = workspace_position(spline, pose[kk], contact[0], None)
            elif free is not None:
                position = workspace_position(spline, pose[kk], free[0], free[1])
            else:
                continue
            b.add_constraint(position, [ws["x"][0], ws["z"][0]], [ws["x"][1], ws["z"][1]])
            if contact is not None:
                b.add_cost(force_cost(w["force"], contact[1]))

    b.add_constraint(total_time(durations), [-INF], [t["max_total"]])
    object_path = [w["object_path"], w["object_path"], w["object_path"] * r_bar * r_bar]
    for i in range(knots - 1):
        b.add_cost(path_cost(object_path, pose[i], pose[i + 1]))
    b.add_cost(goal_cost(w, list(goal) + list(seg["goal_velocity"]), pose[-1], velocity[-1]))
    return b


# --- The bench ---


def solve_group(group, check):
    """Builds the group's NLP once, with the goal pose as parameter, and solves it for each
    goal from the `Seed::Rest` point, timing only the IPOPT calls."""
    goal = ca.SX.sym("goal", 3)
    b = transcription(group["segment"], [goal[0], goal[1], goal[2]])
    x = ca.vertcat(*b.variables)
    # Each block evaluates r(β) on its own, and several blocks read the same contact angle;
    # merging the identical subexpressions keeps SX from repeating the segment selection
    # over every knot of the spline in each of them.
    f, g = ca.cse(b.cost), ca.cse(ca.vertcat(*b.rows))
    solver = ca.nlpsol("holm", "ipopt", {"x": x, "p": goal, "f": f, "g": g}, IPOPT_OPTIONS)
    if check:
        print(
            f"{group['primitive']:<15} {group['object_name']:<7} variables {x.numel():4d} "
            f"constraint rows {g.numel():4d}",
            file=sys.stderr,
        )
    results = []
    for target in group["goals"]:
        started = time.perf_counter()
        sol = solver(x0=b.initial, lbx=b.lower, ubx=b.upper, lbg=b.row_lower, ubg=b.row_upper, p=target)
        solve_ms = (time.perf_counter() - started) * 1e3
        stats = solver.stats()
        results.append(
            {
                "success": stats["return_status"] in SUCCESS,
                "iterations": int(stats["iter_count"]),
                "solve_ms": solve_ms,
                "objective": float(sol["f"]),
            }
        )
    return {
        "primitive": group["primitive"],
        "object_name": group["object_name"],
        "variables": x.numel(),
        "constraints": g.numel(),
        "results": results,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", help="task file written by `dcm bench holm --export-tasks`")
    parser.add_argument("--check", action="store_true", help="print variable and constraint counts to stderr")
    args = parser.parse_args()
    with open(args.tasks) as f:
        groups = json.load(f)["groups"]
    print(json.dumps({"groups": [solve_group(group, args.check) for group in groups]}))


if __name__ == "__main__":
    main()

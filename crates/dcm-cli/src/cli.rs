//! Command-line interface (clap).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use dcm_core::Scenario;

/// dcm — planning for dyadic collaborative manipulation.
#[derive(Debug, Parser)]
#[command(name = "dcm", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Scenario files: check them.
    Scenario {
        #[command(subcommand)]
        command: ScenarioCommand,
    },
    /// Solve a scenario for a fixed structure of the motion (hybrid trajectory optimisation).
    Solve {
        /// Scenario file.
        scenario: PathBuf,
        /// Structure of the motion, e.g. `left=CFC,right=CCC` (default: the scenario's).
        #[arg(long)]
        structure: Option<String>,
        /// Intervals per phase (default: the scenario's); `knots_per_phase` in Python and in
        /// scenario files.
        #[arg(long, visible_alias = "knots-per-phase", value_parser = clap::value_parser!(u32).range(1..=1000))]
        knots: Option<u32>,
        /// Solve this variant of the scenario instead of its base task.
        #[arg(long)]
        variant: Option<String>,
        /// Iteration limit.
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        max_iterations: u32,
        /// NLP method: `interior-point` (primal-dual interior point, the default; `interior`
        /// says the same) or `sqp` (SQP over Clarabel); `method=` in Python.
        #[arg(long, default_value = "interior-point", value_parser = ["interior-point", "interior", "sqp"])]
        method: String,
        /// SQP only: `exact` (exact Hessian made convex by augmentation and shift) or
        /// `block` (per-block convexified, slower to converge but steadier on whole paths).
        #[arg(long, default_value = "exact", value_parser = ["exact", "block"])]
        hessian: String,
        /// Print JSON (with the plan) instead of a summary.
        #[arg(long)]
        json: bool,
        /// Show every iteration: objective, violation, dual and complementarity residuals,
        /// the Hessian's shift and augmentation, the step length, each method's own figures
        /// (JSON: `trace`, one object per iteration).
        #[arg(long)]
        trace: bool,
        /// Draw the hybrid-plan figure into this PNG file (when the solve converged).
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// Write the plan as JSON into this file (when the solve converged), for `dcm sim`.
        #[arg(long, value_name = "FILE.json")]
        out: Option<PathBuf>,
        /// Instead of solving, check the problem's derivatives: per block (for an impact task,
        /// of both impact transcriptions), the largest relative error of its Jacobian and of
        /// its Hessian against central differences, at the seed slightly moved. Exits non-zero
        /// when an error exceeds 1e-4.
        #[arg(long, conflicts_with_all = ["plot", "out"])]
        check_derivatives: bool,
    },
    /// Plan a scenario's task with the bilevel planner: the graph search over the structure
    /// of the motion and HOLM segments solved in order, one line per segment, then a summary.
    Plan {
        /// Scenario file.
        scenario: PathBuf,
        /// Plan this variant of the scenario instead of its base task.
        #[arg(long)]
        variant: Option<String>,
        /// Print JSON (with the plan) instead of progress lines and a summary.
        #[arg(long)]
        json: bool,
        /// Write the plan as JSON into this file.
        #[arg(long, value_name = "FILE.json")]
        out: Option<PathBuf>,
        /// Draw the hybrid-plan figure into this PNG file.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// Let both hands change their grip in one transition (as a handover: the first lands
        /// as the second lets go).
        #[arg(long)]
        simultaneous_regrasp: bool,
        /// Execute the plan in dcm-sim (impedance hands, real contacts, the partner) and report
        /// the executed figures beside the planned ones; exit 1 if they miss the tolerances
        /// (2 cm and 2° from the goal, contact kept 95 %, peak ≤ 1.5 × planned + 10 N).
        #[arg(long)]
        verify: bool,
        /// Seconds planning may take, in (0, 1e6]: a plan not done by then stops with
        /// DEADLINE_EXCEEDED [default: no deadline].
        #[arg(long, value_parser = deadline_seconds)]
        deadline: Option<f64>,
        /// NLP method of every segment: `interior-point` (the default; `interior` says the
        /// same) or `sqp` (SQP over Clarabel).
        #[arg(long, default_value = "interior-point", value_parser = ["interior-point", "interior", "sqp"])]
        method: String,
    },
    /// The whole service in one run: a daemon (recording to MCAP), catalogue plans streamed
    /// from it, and a plan executed in dcm-sim against a partner whose goal switches mid-run,
    /// replanned through the daemon; writes the recording, a plot and the simulation.
    Demo {
        /// Folder for what the demo writes.
        #[arg(long, default_value = "dcm-demo", value_name = "DIR")]
        out: PathBuf,
        /// The MPC's ticks without a time budget or deadline: each runs its iterations whatever they
        /// take and its solution is used, so the outcome does not depend on the machine or
        /// the build (tick times are still measured). For tests and comparisons.
        #[arg(long)]
        untimed: bool,
    },
    /// Serve plans: the planner daemon on an iceoryx2 request-response service (Plan, Replan,
    /// Cancel, Health; segments stream as they are solved). Stops on SIGINT or SIGTERM.
    Serve {
        /// The iceoryx2 service name.
        #[arg(long, default_value = dcm_server::daemon::DEFAULT_SERVICE)]
        service: String,
        /// Worker threads that plan (Health and Cancel never wait for them).
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=256))]
        workers: u32,
        /// Record requests, responses and plans (Foxglove scenes) into an MCAP file in DIR.
        #[arg(long, value_name = "DIR")]
        record: Option<PathBuf>,
    },
    /// Summarise an MCAP recording: channels, message counts, time range.
    Inspect {
        /// The recording.
        file: PathBuf,
        /// Print JSON instead.
        #[arg(long)]
        json: bool,
    },
    /// Ask a running daemon (`dcm serve`) for a plan of a scenario, showing the segments as
    /// they stream in; exits non-zero unless the reply's status is OK.
    Request {
        /// Scenario file (not needed with --health).
        #[arg(required_unless_present = "health")]
        scenario: Option<PathBuf>,
        /// The iceoryx2 service name.
        #[arg(long, default_value = dcm_server::daemon::DEFAULT_SERVICE)]
        service: String,
        /// Plan this variant of the scenario.
        #[arg(long)]
        variant: Option<String>,
        /// Seconds the daemon may take, in (0, 1e6] [default: no deadline].
        #[arg(long, value_parser = deadline_seconds)]
        deadline: Option<f64>,
        /// Let both hands change their grip in one transition.
        #[arg(long)]
        simultaneous_regrasp: bool,
        /// Have the daemon execute the plan in dcm-sim (impedance-controlled hands, real
        /// contacts, the scenario's partner) and report how closely it was followed.
        #[arg(long)]
        simulate: bool,
        /// Ask how the daemon is instead.
        #[arg(long)]
        health: bool,
        /// Print JSON (with the plan) instead of progress lines and a summary.
        #[arg(long)]
        json: bool,
        /// Write the plan as JSON into this file.
        #[arg(long, value_name = "FILE.json")]
        out: Option<PathBuf>,
    },
    /// Simulate a plan (a `.json` plan file, or a `.toml` scenario solved first for its fixed
    /// structure) in rapier: feed-forward playback, or execution with impedance-controlled
    /// hands and real contacts, against the scenario's partner.
    Sim {
        /// A plan file (`.json`, with --scenario) or a scenario (`.toml`).
        input: PathBuf,
        /// The scenario a plan file was made for (object, gravity, partner).
        #[arg(long, value_name = "FILE.toml")]
        scenario: Option<PathBuf>,
        /// A variant of the scenario.
        #[arg(long)]
        variant: Option<String>,
        /// `playback` (forces feed-forward) or `execute` (hands, impedance, contacts)
        /// [default: playback; execute with --estimate].
        #[arg(long, value_parser = ["playback", "execute"])]
        mode: Option<String>,
        /// `2d` (rapier2d) or `3d` (rapier3d, the object extruded, out-of-plane motion locked).
        #[arg(long, default_value = "2d", value_parser = ["2d", "3d"])]
        backend: String,
        /// Simulation step (s) [default: 0.001; 0.00025 for an impact task].
        #[arg(long)]
        step: Option<f64>,
        /// Execution: the hands' impedance stiffness (N/m), unless the plan sets one
        /// [default: 2000; an impact task's stiff gains, K = α_max² M].
        #[arg(long)]
        stiffness: Option<f64>,
        /// Noise on the partner's wrench: `FORCE_STD[,TORQUE_STD]` (N, N·m; held 50 ms).
        #[arg(long, value_name = "N[,N·m]", value_delimiter = ',', num_args = 1..=2)]
        partner_noise: Vec<f64>,
        /// Seed of the partner noise and of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Execution: the hands track the planned pose alone, without correcting the object's
        /// measured error through the grasp (the object's own impedance, docs/sim.md).
        #[arg(long)]
        no_object_impedance: bool,
        /// Execution: the simulated object's mass over the plan's model, less one (0.3: 30 %
        /// heavier; its inertia scales with it). The controller is not told.
        #[arg(long, value_name = "F", allow_negative_numbers = true)]
        mass_error: Option<f64>,
        /// Execution: a further error on the simulated inertia alone (a ratio less one).
        #[arg(long, value_name = "F", allow_negative_numbers = true)]
        inertia_error: Option<f64>,
        /// Execution: the simulated friction coefficient over the model's, less one (−0.2: 20 %
        /// more slippery).
        #[arg(long, value_name = "F", allow_negative_numbers = true)]
        friction_error: Option<f64>,
        /// Execution: the simulated partner's stiffness and damping over the model's, less one.
        #[arg(long, value_name = "F", allow_negative_numbers = true)]
        partner_error: Option<f64>,
        /// Execution: a horizontal push on the object's centre of mass, `N,T,DURATION`: N
        /// newtons along x (negative: along −x) from T seconds for DURATION seconds.
        #[arg(long, value_name = "N,T,DURATION", value_delimiter = ',', allow_hyphen_values = true)]
        push: Vec<f64>,
        /// Execution: noise on the robot's sensors, `N,M,DEG`: standard deviations of each
        /// contact-force component (N), of the object's measured position (m) and orientation
        /// (degrees); seeded by --seed.
        #[arg(long, value_name = "N,M,DEG", value_delimiter = ',')]
        sensor_noise: Vec<f64>,
        /// Execution: who drives the hands — `open-loop` (the plan tracked, its forces fed
        /// forward, the object's error corrected through the grasp) or `mpc` (the running
        /// segment re-solved every tick from the measured state, docs/mpc.md)
        /// [default: open-loop; mpc with --estimate].
        #[arg(long, value_parser = ["open-loop", "mpc"])]
        control: Option<String>,
        /// The loop without an oracle: the robot is told the task without its switches (the
        /// simulated partner keeps them, hidden), estimates the partner's intention online from
        /// its sensors, and replans when the partner's goal or role departs from its model
        /// (docs/estimate.md). Implies --mode execute --control mpc.
        #[arg(long)]
        estimate: bool,
        /// Instead of --estimate, the loop it is measured against: the robot is told the
        /// task without its switches, and each switch as it happens (an oracle), replanning
        /// for it then. Implies --mode execute --control mpc.
        #[arg(long, conflicts_with = "estimate")]
        oracle: bool,
        /// Under --control mpc: the control rate (Hz).
        #[arg(long, value_name = "HZ", default_value_t = 100.0)]
        control_rate: f64,
        /// Under --control mpc: go on with the plan when the MPC finds it lost, instead of
        /// asking the planner for a new one from the measured state.
        #[arg(long)]
        no_replan: bool,
        /// Under --control mpc: ticks without a time budget or deadline: each runs its iterations whatever they
        /// take and its solution is used, so the outcome does not depend on the machine or
        /// the build (tick times are still measured). For tests and comparisons.
        #[arg(long)]
        untimed: bool,
        /// Print JSON instead of a summary.
        #[arg(long)]
        json: bool,
        /// Draw planned against simulated trajectories into this PNG file.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// Record the plan and the simulation into this MCAP file (Foxglove; `dcm inspect`);
        /// under --control mpc also the MPC's predictions and every tick's solve statistics.
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
    },
    /// Benchmarks: medians and ratios.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// The bilevel planner on SPEC §5's five task groups and the goal-change scenario, next
    /// to the reference's table.
    Bilevel {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Tasks per group.
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        per_group: u32,
        /// Seed of the task set.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The scenario whose task (object, agent, partner) the groups vary.
        #[arg(long, default_value = "examples/scenarios/dyadic_box_rotate_180.toml")]
        scenario: PathBuf,
        /// The goal-change scenario.
        #[arg(long, default_value = "examples/scenarios/goal_change_150_to_m55.toml")]
        goal_change: PathBuf,
        /// Let both hands change their grip in one transition.
        #[arg(long)]
        simultaneous_regrasp: bool,
        /// NLP method of every segment: `interior-point` (the default) or `sqp`.
        #[arg(long, default_value = "interior-point", value_parser = ["interior-point", "interior", "sqp"])]
        method: String,
    },
    /// Every non-impact catalogue scenario and variant planned by the bilevel planner and
    /// executed in dcm-sim (impedance hands, real contacts, the partner): deviation, duration,
    /// RMSE, peak force against planned, contact kept, final error against the goal, ok.
    Execution {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Scenario files, or directories of them.
        #[arg(default_value = "examples/scenarios")]
        scenarios: Vec<PathBuf>,
        /// Only the scenarios of these names (comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Plan every task with the default corridor and carrying limits where it sets none.
        #[arg(long)]
        carrying: bool,
    },
    /// Every catalogue task `dcm solve` takes (a structure, no impact) and its variants, solved
    /// whole-path by the interior point and by the SQP in turn: medians, iterations,
    /// objectives and the SQP's time over the interior point's.
    Paths {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Scenario files, or directories of them.
        #[arg(default_value = "examples/scenarios")]
        scenarios: Vec<PathBuf>,
        /// Only these tasks, `scenario` or `scenario/variant` (comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Solves per method and task for the medians.
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        repeats: u32,
        /// Iteration limit of each solve.
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        max_iterations: u32,
    },
    /// The hybrid MPC against open loop: the catalogue's two-hand tasks, other shapes and
    /// partners from a follower to a firm leader, each executed in dcm-sim under model errors,
    /// a push and sensor noise hidden from the controller; success, RMSE, peak force and the
    /// MPC's tick times per case.
    Mpc {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// The catalogue's directory (the bench's tasks are its scenarios and variations of them).
        #[arg(long, default_value = "examples/scenarios")]
        scenarios: PathBuf,
        /// Only these tasks, by full name (`scenario` or `scenario/variant`; comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Only these disturbances (comma-separated): nominal, mass+30%, mass-30%, friction-20%,
        /// push, partner+50%, sensor-noise.
        #[arg(long, value_delimiter = ',')]
        disturbance: Vec<String>,
        /// The MPC's control rate (Hz).
        #[arg(long, default_value_t = 100.0)]
        control_rate: f64,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Ticks without a time budget or deadline: each runs its iterations whatever they
        /// take and its solution is used, so the outcome does not depend on the machine or
        /// the build (tick times are still measured). For tests and comparisons.
        #[arg(long)]
        untimed: bool,
    },
    /// The partner's intention estimated online with no oracle, against the oracle:
    /// `goal_change_150_to_m55`, `partner_goal_swing` switching 30° → 60°, seeded random
    /// partners with hidden switches and noise-only runs, under the MPC with sensor noise
    /// (detection latency, false alarms, the estimate's errors 1 s after a switch, success
    /// with the estimator and with the oracle; docs/estimate.md).
    Estimate {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// The catalogue's directory.
        #[arg(long, default_value = "examples/scenarios")]
        scenarios: PathBuf,
        /// Random partners (K 0–200 N/m, one or two switches each).
        #[arg(long, default_value_t = 20)]
        partners: usize,
        /// Noise-only runs (a minute each, without switches).
        #[arg(long, default_value_t = 10)]
        noise_only: usize,
        /// Seed of the partners, their switches and the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only these cases, by name (comma-separated).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// The MPC's ticks without a time budget or deadline: the outcomes do not depend on
        /// the machine (for tests and comparisons).
        #[arg(long)]
        untimed: bool,
    },
    /// SPEC §2's accuracy table: box_translate_rotate at 2, 4 and 8 knots per phase, played
    /// back open loop in rapier, RMSE per DoF next to the reference's.
    Accuracy {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// The scenario (with variants `knots_2` and `knots_8`).
        #[arg(long, default_value = "examples/scenarios/box_translate_rotate.toml")]
        scenario: PathBuf,
        /// `2d`, `3d` or `both`.
        #[arg(long, default_value = "both", value_parser = ["2d", "3d", "both"])]
        backend: String,
    },
    /// The bilevel planner called from Rust, repeated on each scenario's task: the medians the
    /// Python package's harness compares `dcm.plan` with.
    Plan {
        /// Scenario files.
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        /// Plans timed per scenario (after one warm-up).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        repeat: u32,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// What the daemon costs beyond planning: Health round trips, and Plan round trips of a
    /// 12-segment plan less the planning time (an in-process daemon on iceoryx2).
    Ipc {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Health requests timed.
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
        health: u32,
        /// Plan requests timed.
        #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        plans: u32,
    },
    /// SPEC §6: halting a box arriving at speed in dcm-sim by pure compliance, the
    /// impact-agnostic plan and the impact-aware plan; the halt-and-push sweep.
    Impact {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// The halting scenario (its variants are compared too).
        #[arg(long, default_value = "examples/scenarios/halt_moving_object.toml")]
        halt: PathBuf,
        /// The halt-and-push scenario (its variants are the sweep).
        #[arg(long, default_value = "examples/scenarios/halt_and_push.toml")]
        push: PathBuf,
        /// Solves per planning time (the median is reported).
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        repeat: u32,
    },
    /// The SQP solver on the Hock–Schittkowski collection and a constrained Rosenbrock.
    Nlp {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Solves per problem for the medians.
        #[arg(long, default_value_t = 25, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        repeats: u32,
    },
    /// Every HOLM primitive on a seeded task set, dcm against CasADi + IPOPT on the same NLP.
    Holm {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Tasks per reference object (circle, square, box).
        #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        per_object: u32,
        /// Seed of the task set.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only these primitives, comma-separated (e.g. `Cnt2Sw,Cnt&Sw2Cnt`).
        #[arg(long, value_delimiter = ',')]
        primitives: Vec<String>,
        /// Intervals per phase.
        #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(2..=1000))]
        knots: u32,
        /// Iteration limit.
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        max_iterations: u32,
        /// NLP method: `interior-point` (the default) or `sqp`; with `sqp` the interior point
        /// solves the same tasks beside it (`interior_success_rate`, `interior_median_ms`, …).
        #[arg(long, default_value = "interior-point", value_parser = ["interior-point", "interior", "sqp"])]
        method: String,
        /// Skip the CasADi + IPOPT baseline.
        #[arg(long)]
        no_baseline: bool,
        /// Write the task set as the baseline reads it into this file, and stop.
        #[arg(long, value_name = "FILE.json")]
        export_tasks: Option<PathBuf>,
    },
    /// Whole-path TO on box_translate_rotate with 1–4 contact changes per arm: variables and
    /// time per SQP iteration, next to SPEC §2's scaling table.
    Scaling {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// The scenario (with variants `changes_2`, `changes_3`, `changes_4`).
        #[arg(long, default_value = "examples/scenarios/box_translate_rotate.toml")]
        scenario: PathBuf,
        /// SQP iterations timed per solve.
        #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        iterations: u32,
        /// Solves per row for the medians.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
        repeats: u32,
    },
}

#[derive(Debug, Subcommand)]
enum ScenarioCommand {
    /// Load and validate scenario files; one summary line per file, errors on stderr, non-zero
    /// exit if any file is invalid. A directory stands for the `.toml` files in it.
    Check {
        /// Scenario files or directories of them.
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
    },
}

/// Parses the command line and runs the command.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Scenario { command: ScenarioCommand::Check { files } } => scenario_check(&files),
        Command::Bench { command: BenchCommand::Impact { json, halt, push, repeat } } => {
            print_report(dcm_bench::impact::run(&halt, &push, repeat as usize), json, dcm_bench::impact::table)
        }
        Command::Bench { command: BenchCommand::Nlp { json, repeats } } => bench_nlp(json, repeats as usize),
        Command::Bench { command: BenchCommand::Plan { scenarios, repeat, json } } => {
            print_report(dcm_bench::plan::run(&scenarios, repeat as usize), json, dcm_bench::plan::table)
        }
        Command::Bench { command: BenchCommand::Ipc { json, health, plans } } => {
            print_report(dcm_bench::ipc::run(health as usize, plans as usize), json, dcm_bench::ipc::table)
        }
        Command::Bench {
            command:
                BenchCommand::Holm {
                    json,
                    per_object,
                    seed,
                    primitives,
                    knots,
                    max_iterations,
                    method,
                    no_baseline,
                    export_tasks,
                },
        } => {
            let options = dcm_bench::holm::HolmOptions {
                per_object: per_object as usize,
                seed,
                primitives,
                knots_per_phase: knots as usize,
                max_iterations: max_iterations as usize,
                method: nlp_method(&method),
                baseline: !no_baseline,
                ..Default::default()
            };
            bench_holm(&options, json, export_tasks.as_deref())
        }
        Command::Bench {
            command:
                BenchCommand::Bilevel { json, per_group, seed, scenario, goal_change, simultaneous_regrasp, method },
        } => {
            let grid = dcm_search::GridSettings { simultaneous_regrasp, ..Default::default() };
            let method = nlp_method(&method);
            let report = dcm_bench::bilevel::run(&scenario, &goal_change, per_group as usize, seed, grid, method);
            print_report(report, json, dcm_bench::bilevel::table)
        }
        Command::Bench { command: BenchCommand::Execution { json, scenarios, only, carrying } } => {
            let report = dcm_bench::execution::run(&scenarios, &only, carrying);
            print_report(report, json, dcm_bench::execution::table)
        }
        Command::Bench { command: BenchCommand::Paths { json, scenarios, only, repeats, max_iterations } } => {
            let report = dcm_bench::paths::run(&scenarios, &only, repeats as usize, max_iterations as usize);
            print_report(report, json, dcm_bench::paths::table)
        }
        Command::Bench {
            command: BenchCommand::Mpc { json, scenarios, only, disturbance, control_rate, seed, untimed },
        } => {
            let disturbances: Result<Vec<_>, String> =
                disturbance.iter().map(|d| dcm_bench::mpc::Disturbance::parse(d)).collect();
            let report = disturbances.and_then(|disturbances| {
                dcm_bench::mpc::run(&dcm_bench::mpc::MpcBenchOptions {
                    scenarios,
                    only,
                    disturbances,
                    control_rate,
                    seed,
                    settings: None,
                    untimed,
                })
            });
            print_report(report, json, dcm_bench::mpc::table)
        }
        Command::Bench {
            command: BenchCommand::Estimate { json, scenarios, partners, noise_only, seed, only, untimed },
        } => {
            let options =
                dcm_bench::estimate::EstimateBenchOptions { scenarios, partners, noise_only, seed, only, untimed };
            print_report(dcm_bench::estimate::run(&options), json, dcm_bench::estimate::table)
        }
        Command::Bench { command: BenchCommand::Accuracy { json, scenario, backend } } => {
            let backends = match backend.as_str() {
                "2d" => vec![dcm_sim::Backend::TwoD],
                "3d" => vec![dcm_sim::Backend::ThreeD],
                _ => dcm_sim::Backend::ALL.to_vec(),
            };
            let report = dcm_bench::accuracy::run(&scenario, &backends);
            print_report(report, json, dcm_bench::accuracy::table)
        }
        Command::Bench { command: BenchCommand::Scaling { json, scenario, iterations, repeats } } => {
            let report = dcm_bench::scaling::run(&scenario, iterations as usize, repeats as usize);
            print_report(report, json, dcm_bench::scaling::table)
        }
        Command::Demo { out, untimed } => {
            let options = crate::demo::DemoOptions { out, untimed, ..Default::default() };
            match crate::demo::run(&options, &mut |line| println!("{line}")) {
                Ok(s) => {
                    println!("written:");
                    if let Some(r) = &s.recording {
                        println!(
                            "  {}  the daemon's recording (requests, replies, plans as Foxglove scenes; `dcm inspect` it)",
                            r.display()
                        );
                    }
                    println!(
                        "  {}  the plan and its execution under the MPC, with its predictions and ticks (MCAP, Foxglove)",
                        s.simulation.display()
                    );
                    println!("  {}  the replanned plan's figure", s.plot.display());
                    println!("  {}  the replanned plan (JSON, for `dcm sim`)", s.plan.display());
                    ExitCode::SUCCESS
                }
                Err(e) => failure(e),
            }
        }
        Command::Inspect { file, json } => {
            print_report(dcm_server::record::inspect(&file), json, dcm_server::record::describe)
        }
        Command::Serve { service, workers, record } => {
            let options =
                dcm_server::daemon::ServeOptions { service, workers: workers as usize, record, ..Default::default() };
            let mut ready = |s: &dcm_server::daemon::ServeSummary| {
                eprintln!(
                    "dcm serve: serving `{}` with {} workers (pid {}){}{}",
                    options.service,
                    options.workers,
                    std::process::id(),
                    s.recording.as_ref().map_or_else(String::new, |p| format!(", recording to {}", p.display())),
                    if s.cleaned_dead_nodes > 0 {
                        format!("; removed what {} dead processes left", s.cleaned_dead_nodes)
                    } else {
                        String::new()
                    }
                );
            };
            match dcm_server::daemon::serve(&options, None, &mut ready) {
                Ok(s) => {
                    eprintln!(
                        "dcm serve: stopped after {:.1} s, {} requests{}",
                        s.uptime_s,
                        s.requests,
                        s.recording
                            .as_ref()
                            .map_or_else(String::new, |p| format!("; recording closed: {}", p.display()))
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => failure(e),
            }
        }
        Command::Request {
            scenario,
            service,
            variant,
            deadline,
            simultaneous_regrasp,
            simulate,
            health,
            json,
            out,
        } => {
            let summary = if health {
                dcm_server::request::health(&service)
            } else {
                let options = dcm_server::request::RequestOptions {
                    service,
                    variant,
                    deadline_s: deadline.unwrap_or(0.0),
                    simultaneous_regrasp,
                    simulate,
                };
                let mut progress = |line: &dcm_server::request::SegmentLine| {
                    if !json {
                        println!("{}", dcm_server::request::segment_line(line));
                    }
                };
                let path = scenario.unwrap_or_else(|| unreachable!("clap requires a scenario without --health"));
                dcm_server::request::plan(&path, &options, &mut progress)
            };
            let summary = match summary {
                Ok(s) => s,
                Err(e) => return failure(e),
            };
            let printed = print_result(&summary, json, dcm_server::request::describe);
            if let Some(plan) = &summary.plan
                && !write_plan(plan, out.as_deref())
            {
                return ExitCode::FAILURE;
            }
            if summary.status != "OK" {
                return ExitCode::FAILURE;
            }
            printed
        }
        Command::Plan { scenario, variant, json, out, plot, simultaneous_regrasp, verify, deadline, method } => {
            let grid = dcm_search::GridSettings { simultaneous_regrasp, ..Default::default() };
            let method = nlp_method(&method);
            let options = dcm_server::planning::PlanOptions { variant, grid, verify, deadline_s: deadline, method };
            plan(&scenario, &options, json, out.as_deref(), plot.as_deref())
        }
        Command::Sim {
            input,
            scenario,
            variant,
            mode,
            backend,
            step,
            stiffness,
            partner_noise,
            seed,
            no_object_impedance,
            mass_error,
            inertia_error,
            friction_error,
            partner_error,
            push,
            sensor_noise,
            control,
            control_rate,
            no_replan,
            untimed,
            estimate,
            oracle,
            json,
            plot,
            record,
        } => {
            let partner_noise = match partner_noise.as_slice() {
                [] => None,
                [f] => Some((*f, 0.0)),
                [f, t] => Some((*f, *t)),
                _ => unreachable!("clap takes one or two values"),
            };
            for (values, field, form) in [
                (&push, dcm_server::error::Field::Push, "N,T,DURATION"),
                (&sensor_noise, dcm_server::error::Field::SensorNoise, "N,M,DEG"),
            ] {
                if !values.is_empty() && values.len() != 3 {
                    let problem = format!("three numbers, {form}, got {}", values.len());
                    return failure(dcm_server::error::AppError::option(field, problem));
                }
            }
            let options = dcm_server::sim::SimOptions {
                scenario,
                variant,
                mode: match mode.as_deref() {
                    Some("execute") => dcm_server::sim::Mode::Execute,
                    None if estimate || oracle => dcm_server::sim::Mode::Execute,
                    _ => dcm_server::sim::Mode::Playback,
                },
                backend: if backend == "3d" { dcm_sim::Backend::ThreeD } else { dcm_sim::Backend::TwoD },
                step,
                stiffness,
                partner_noise,
                seed,
                object_impedance: !no_object_impedance,
                disturbances: dcm_server::sim::disturbances_of(
                    [mass_error, inertia_error, friction_error, partner_error].map(|e| e.unwrap_or(0.0)),
                    &match push.as_slice() {
                        [force, start, duration] => vec![(*force, *start, *duration)],
                        _ => Vec::new(),
                    },
                    match sensor_noise.as_slice() {
                        [force, position, angle_deg] => Some((*force, *position, *angle_deg)),
                        _ => None,
                    },
                    seed,
                ),
                solve: dcm_server::solve::SolveOptions { max_iterations: 300, ..Default::default() },
                control: match dcm_server::control::Control::parse(
                    control.as_deref().unwrap_or(if estimate || oracle { "mpc" } else { "open-loop" }),
                ) {
                    Ok(c) => c,
                    Err(e) => return failure(e),
                },
                mpc: match dcm_server::control::mpc_settings(control_rate) {
                    Ok(m) if untimed => m.untimed(),
                    Ok(m) => m,
                    Err(e) => return failure(e),
                },
                record,
                replan: !no_replan,
                estimate: estimate.then(dcm_server::control::EstimatorSettings::default),
                oracle,
            };
            sim(&input, &options, json, plot.as_deref())
        }
        Command::Solve {
            scenario,
            structure,
            knots,
            variant,
            max_iterations,
            method,
            hessian,
            json,
            trace,
            plot,
            out,
            check_derivatives,
        } => {
            let options = dcm_server::solve::SolveOptions {
                structure,
                knots: knots.map(|k| k as usize),
                max_iterations: max_iterations as usize,
                block_hessian: hessian == "block",
                sqp: method == "sqp",
                variant,
                trace,
            };
            if check_derivatives {
                return derivatives(&scenario, &options, json);
            }
            solve(&scenario, &options, json, plot.as_deref(), out.as_deref())
        }
    }
}

fn derivatives(scenario: &Path, options: &dcm_server::solve::SolveOptions, json: bool) -> ExitCode {
    let report = match dcm_server::solve::check_derivatives(scenario, options) {
        Ok(r) => r,
        Err(e) => return failure(e),
    };
    let printed = print_result(&report, json, dcm_server::solve::describe_derivatives);
    if printed != ExitCode::SUCCESS {
        return printed;
    }
    if report.ok {
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "error: {}: derivatives off by {:.2e} in block `{}`",
            report.task,
            report.max_error,
            report.worst_block.as_deref().unwrap_or("?")
        );
        ExitCode::FAILURE
    }
}

fn plan(
    scenario: &Path,
    options: &dcm_server::planning::PlanOptions,
    json: bool,
    out: Option<&Path>,
    plot: Option<&Path>,
) -> ExitCode {
    let variant = options.variant.as_deref();
    let mut progress = |line: &dcm_search::SegmentReport| {
        if !json {
            println!("{}", dcm_server::planning::progress_line(line));
        }
    };
    let summary = match dcm_server::planning::plan(scenario, options, &mut progress) {
        Ok(s) => s,
        Err(e) => return failure(e),
    };
    let printed = print_result(&summary, json, dcm_server::planning::describe);
    if let Some(plan) = &summary.plan
        && !(write_plan(plan, out) && draw_plan(plan, scenario, variant, plot))
    {
        return ExitCode::FAILURE;
    }
    if summary.status != dcm_server::Outcome::Ok || summary.verification.as_ref().is_some_and(|v| !v.verified) {
        return ExitCode::FAILURE;
    }
    printed
}

fn sim(input: &Path, options: &dcm_server::sim::SimOptions, json: bool, plot: Option<&Path>) -> ExitCode {
    let summary = match dcm_server::sim::sim(input, options) {
        Ok(summary) => summary,
        Err(e) => return failure(e),
    };
    for warning in &summary.warnings {
        eprintln!("warning: {warning}");
    }
    let printed = print_result(&summary, json, dcm_server::sim::describe);
    if let Some(path) = plot
        && !written("plot", path, crate::plot::sim_overlay(&summary, path))
    {
        return ExitCode::FAILURE;
    }
    printed
}

fn solve(
    scenario: &Path,
    options: &dcm_server::solve::SolveOptions,
    json: bool,
    plot: Option<&Path>,
    out: Option<&Path>,
) -> ExitCode {
    let summary = match dcm_server::solve::solve(scenario, options) {
        Ok(s) => s,
        Err(e) => return failure(e),
    };
    let printed = print_result(&summary, json, dcm_server::solve::describe);
    let Some(plan) = &summary.plan else { return ExitCode::FAILURE };
    if !(write_plan(plan, out) && draw_plan(plan, scenario, options.variant.as_deref(), plot)) {
        return ExitCode::FAILURE;
    }
    printed
}

/// Prints the error that stopped a command.
/// A deadline in seconds: in (0, 1e6] (no flag: none), as `deadline=` in Python.
fn deadline_seconds(text: &str) -> Result<f64, String> {
    let seconds = text.parse::<f64>().map_err(|_| format!("must be a number of seconds in (0, 1e6], got {text}"))?;
    dcm_server::planning::PlanOptions::check_deadline(seconds).map_err(|e| e.problem().to_string())
}

fn failure(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::FAILURE
}

/// Says on stderr that `what` was written to `path`, or why not; whether it was.
fn written(what: &str, path: &Path, result: Result<(), String>) -> bool {
    match result {
        Ok(()) => {
            eprintln!("{what} written to {}", path.display());
            true
        }
        Err(e) => {
            eprintln!("error: {e}");
            false
        }
    }
}

/// Writes the plan as JSON into `path`, if given.
fn write_plan(plan: &dcm_core::Plan, path: Option<&Path>) -> bool {
    path.is_none_or(|path| {
        written("plan", path, std::fs::write(path, plan.to_json()).map_err(|e| format!("{}: {e}", path.display())))
    })
}

/// Draws the hybrid-plan figure of `plan` for the scenario's task into `path`, if given.
fn draw_plan(plan: &dcm_core::Plan, scenario: &Path, variant: Option<&str>, path: Option<&Path>) -> bool {
    path.is_none_or(|path| {
        let drawn = dcm_core::Scenario::load(scenario)
            .map_err(|e| e.to_string())
            .and_then(|s| Ok(dcm_server::solve::pick_task(&s, variant)?.object.clone()))
            .and_then(|object| crate::plot::hybrid_plan(plan, &object, path));
        written("plot", path, drawn)
    })
}

/// Prints a summary as JSON or in words.
fn print_result<T: serde::Serialize>(summary: &T, json: bool, describe: fn(&T) -> String) -> ExitCode {
    if json {
        print_json(summary)
    } else {
        print!("{}", describe(summary));
        ExitCode::SUCCESS
    }
}

/// Prints a report as JSON or as its table, or the error that stopped it.
fn print_report<T: serde::Serialize, E: std::fmt::Display>(
    report: Result<T, E>,
    json: bool,
    table: fn(&T) -> String,
) -> ExitCode {
    match report {
        Ok(report) => print_result(&report, json, table),
        Err(e) => failure(e),
    }
}

/// Prints a value as pretty JSON on stdout.
fn print_json<T: serde::Serialize>(value: &T) -> ExitCode {
    match serde_json::to_string_pretty(value) {
        Ok(text) => {
            println!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: cannot write JSON: {e}");
            ExitCode::FAILURE
        }
    }
}

fn bench_holm(options: &dcm_bench::holm::HolmOptions, json: bool, export: Option<&Path>) -> ExitCode {
    if let Some(path) = export {
        return match dcm_bench::holm::export(options, path) {
            Ok(()) => {
                eprintln!("tasks written to {}", path.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    print_report(dcm_bench::holm::run(options), json, dcm_bench::holm::table)
}

fn bench_nlp(json: bool, repeats: usize) -> ExitCode {
    let report = dcm_bench::nlp(repeats);
    if json {
        return print_json(&report);
    }
    print!("{}", dcm_bench::nlp_table(&report));
    ExitCode::SUCCESS
}

fn scenario_check(inputs: &[PathBuf]) -> ExitCode {
    let mut files = Vec::new();
    for input in inputs {
        match expand(input) {
            Ok(mut found) => files.append(&mut found),
            Err(message) => {
                eprintln!("error: {message}");
                return ExitCode::FAILURE;
            }
        }
    }
    let mut failed = 0usize;
    for file in &files {
        match Scenario::load(file) {
            Ok(scenario) => println!("ok      {}  {}", file.display(), scenario.summary()),
            Err(e) => {
                failed += 1;
                println!("INVALID {}", file.display());
                eprintln!("error: {e}");
            }
        }
    }
    let total = files.len();
    println!("{} of {total} scenario files valid", total - failed);
    if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE }
}

/// A file as itself; a directory as its `.toml` files, sorted.
fn expand(path: &Path) -> Result<Vec<PathBuf>, String> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let entries = std::fs::read_dir(path).map_err(|e| format!("{}: cannot read directory: {e}", path.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no .toml files in this directory", path.display()));
    }
    Ok(files)
}

/// The NLP method a `--method` value names (clap has checked it is one of them).
fn nlp_method(name: &str) -> dcm_core::nlp::Method {
    if name == "sqp" { dcm_core::nlp::Method::Sqp } else { dcm_core::nlp::Method::InteriorPoint }
}

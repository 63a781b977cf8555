"""What planning from Python costs beyond planning from Rust: `dcm.plan(task)` timed here, and
the same plans timed by `dcm bench plan` (the planner called from Rust, in a process of its
own), each after a warm-up; medians and their ratio per scenario.

    python crates/dcm-py/bench/plan_overhead.py [--repeat 20] [--dcm target/release/dcm] [--json]

Use a release wheel and a release binary (scripts/bench-python.sh builds both). Target: the
Python median within 5 % of the Rust median.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path

import dcm

ROOT = Path(__file__).resolve().parents[3]
SCENARIOS = ["box_translate_rotate", "unsupported_rotation_90", "dyadic_box_rotate_180"]


def python_medians(paths, repeat):
    rows = {}
    for path in paths:
        task = dcm.Scenario.load(path).task()
        dcm.plan(task)  # warm-up
        ms = []
        for _ in range(repeat):
            started = time.perf_counter()
            plan = dcm.plan(task)
            ms.append((time.perf_counter() - started) * 1e3)
        rows[task.name] = {"median_ms": statistics.median(ms), "min_ms": min(ms), "status": plan.status}
    return rows


def rust_medians(binary, paths, repeat):
    out = subprocess.run(
        [str(binary), "bench", "plan", *map(str, paths), "--repeat", str(repeat), "--json"],
        check=True, capture_output=True, text=True,
    )
    return {r["task"]: r for r in json.loads(out.stdout)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=3, help="Rust and Python alternate this many times")
    parser.add_argument("--dcm", type=Path, default=ROOT / "target" / "release" / "dcm")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    paths = [ROOT / "examples" / "scenarios" / f"{s}.toml" for s in SCENARIOS]
    rust, python = {}, {}
    for _ in range(args.rounds):
        for name, row in rust_medians(args.dcm, paths, args.repeat).items():
            rust.setdefault(name, []).append(row["median_ms"])
        for name, row in python_medians(paths, args.repeat).items():
            python.setdefault(name, []).append(row["median_ms"])
    report = []
    for name in rust:
        r, p = statistics.median(rust[name]), statistics.median(python[name])
        report.append({"task": name, "rust_median_ms": r, "python_median_ms": p, "ratio": p / r})
    if args.json:
        print(json.dumps({"rows": report, "repeat": args.repeat, "rounds": args.rounds, "target_ratio": 1.05}, indent=2))
        return
    print(f"dcm.plan from Python against the planner from Rust ({args.rounds} rounds × {args.repeat} plans, medians of round medians)")
    print(f"{'task':<28} {'Rust ms':>9} {'Python ms':>10} {'ratio':>7}")
    for row in report:
        print(f"{row['task']:<28} {row['rust_median_ms']:>9.2f} {row['python_median_ms']:>10.2f} {row['ratio']:>7.3f}")
    worst = max(row["ratio"] for row in report)
    print(f"target: ratio < 1.05 ({'met' if worst < 1.05 else 'not met'}; worst {worst:.3f})")


if __name__ == "__main__":
    main()

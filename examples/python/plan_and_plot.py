"""Plans a catalogue scenario with dcm, plays the plan back in dcm-sim, and saves its figure.

    python examples/python/plan_and_plot.py [SCENARIO.toml] [--out DIR]

Needs the dcm package (crates/dcm-py: `maturin build`, then `pip install` the wheel) and
matplotlib.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import dcm

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=ROOT / "examples/scenarios/box_translate_rotate.toml", type=Path)
    parser.add_argument("--out", default=Path("dcm-python-example"), type=Path)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    scenario = dcm.Scenario.load(args.scenario)
    plan = dcm.plan(scenario, on_segment=lambda s: print(f"  segment {s['index']}: {s['primitive']} ({s['solve_ms']:.1f} ms)"))
    report = plan.report
    print(f"{plan.task}: {len(plan)} knots, {len(plan.segments)} segments over {plan.duration:.2f} s, "
          f"planned in {report['total_ms']:.1f} ms, goal reached: {report['reached_goal']}")
    peak = np.linalg.norm(plan.forces, axis=2).max()
    print(f"pose {plan.pose.shape}, forces {plan.forces.shape}, contacts {plan.in_contact.shape}; peak force {peak:.1f} N")

    trace = dcm.sim.playback(plan)
    rmse = trace.rmse
    print(f"played back in dcm-sim: RMSE x {rmse['x'] * 1e3:.1f} mm, z {rmse['z'] * 1e3:.1f} mm, φ {rmse['phi_deg']:.2f}°")

    figure = args.out / f"{scenario.name}.png"
    plan.plot(figure)
    (args.out / f"{scenario.name}.json").write_text(plan.to_json())
    print(f"wrote {figure} and {args.out / (scenario.name + '.json')}")


if __name__ == "__main__":
    main()

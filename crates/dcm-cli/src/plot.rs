//! The hybrid-plan figure (`--plot FILE.png`): object x, z and φ over time, each arm's contact
//! force and distance to the surface, with each arm's free-motion phases shaded.

use std::path::Path;

use dcm_core::geometry::Vec2;
use dcm_core::{Object, Plan};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// Fonts tried for the labels, in order, after `$DCM_FONT`.
const FONTS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

fn load_font() -> Result<(), String> {
    let candidates: Vec<String> =
        std::env::var("DCM_FONT").into_iter().chain(FONTS.iter().map(|s| s.to_string())).collect();
    for path in &candidates {
        if let Ok(bytes) = std::fs::read(path) {
            // plotters keeps the font for the process's lifetime.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            return register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| format!("{path}: not a usable TrueType font"));
        }
    }
    Err(format!(
        "no font for the plot's labels (looked for $DCM_FONT and {}); set DCM_FONT to a .ttf file",
        FONTS.join(", ")
    ))
}

const ARM_COLOURS: [RGBColor; 2] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40)];

/// The figure's title: the task, and the plan's one primitive, or its segments' primitives in
/// order (the first six, then how many more).
fn title(plan: &Plan) -> String {
    const SHOWN: usize = 6;
    let names: Vec<String> = plan.segments.iter().map(|s| s.primitive.name()).collect();
    match names.as_slice() {
        [] => plan.task.clone(),
        [one] => format!("{} — {one}", plan.task),
        many => {
            let mut shown = many.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(" → ");
            if many.len() > SHOWN {
                shown.push_str(&format!(" → … ({} more)", many.len() - SHOWN));
            }
            format!("{} — {} segments: {shown}", plan.task, many.len())
        }
    }
}

/// Draws the figure of `plan` for `object` into a PNG at `path`.
pub fn hybrid_plan(plan: &Plan, object: &Object, path: &Path) -> Result<(), String> {
    load_font()?;
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (1000, 1100)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(&title(plan), ("sans-serif", 22))?;
        let panels = root.split_evenly((4, 1));
        let t: Vec<f64> = plan.knots.iter().map(|k| k.t).collect();
        let (t0, t1) = (t[0], *t.last().unwrap_or(&t[0]));
        let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
        let spline = object.shape.spline();
        let free_intervals = |e: usize| -> Vec<(f64, f64)> {
            plan.phases.iter().filter(|p| !p.in_contact[e]).map(|p| (p.start, p.start + p.duration)).collect()
        };
        let range = |values: &[f64]| {
            let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let pad = ((hi - lo) * 0.1).max(1e-3);
            (lo - pad)..(hi + pad)
        };
        type Series = (String, RGBColor, Vec<f64>);
        let panel = |area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
                     title: &str,
                     unit: &str,
                     series: Vec<Series>,
                     shade: bool|
         -> Result<(), Box<dyn std::error::Error>> {
            let all: Vec<f64> = series.iter().flat_map(|s| s.2.iter().copied()).collect();
            let y = range(&all);
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(55)
                .build_cartesian_2d(t0..t1, y.clone())?;
            chart.configure_mesh().x_desc("t (s)").y_desc(unit).draw()?;
            if shade {
                for (e, colour) in ARM_COLOURS.iter().enumerate().take(plan.end_effectors.len()) {
                    for (a, b) in free_intervals(e) {
                        chart.draw_series(std::iter::once(Rectangle::new(
                            [(a, y.start), (b, y.end)],
                            colour.mix(0.12).filled(),
                        )))?;
                    }
                }
            }
            for (name, colour, values) in series {
                chart
                    .draw_series(LineSeries::new(t.iter().copied().zip(values), colour.stroke_width(2)))?
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
            }
            chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
            Ok(())
        };
        let x: Vec<f64> = plan.knots.iter().map(|k| k.pose.x).collect();
        let z: Vec<f64> = plan.knots.iter().map(|k| k.pose.z).collect();
        let phi: Vec<f64> = plan.knots.iter().map(|k| k.pose.phi.to_degrees()).collect();
        panel(
            &panels[0],
            "object position",
            "m",
            vec![("x".into(), ARM_COLOURS[0], x), ("z".into(), ARM_COLOURS[1], z)],
            false,
        )?;
        panel(&panels[1], "object rotation", "φ (°)", vec![("φ".into(), RGBColor(44, 160, 44), phi)], false)?;
        let arms = |f: &dyn Fn(usize, &dcm_core::plan::Knot) -> f64| -> Vec<Series> {
            plan.end_effectors
                .iter()
                .enumerate()
                .map(|(e, side)| (side.to_string(), ARM_COLOURS[e % 2], plan.knots.iter().map(|k| f(e, k)).collect()))
                .collect()
        };
        let force = arms(&|e, k| k.end_effectors[e].force.norm());
        panel(&panels[2], "contact force (free motion shaded)", "|f| (N)", force, true)?;
        let distance = arms(&|e, k| {
            let q = (k.end_effectors[e].position - Vec2::new(k.pose.x, k.pose.z)).rotated(-k.pose.phi);
            q.norm() - spline.radius(q.z.atan2(q.x))
        });
        panel(&panels[3], "distance to the surface (free motion shaded)", "m", distance, true)?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| format!("{}: cannot draw the plot: {e}", path.display()))
}

/// Draws planned (dashed) against simulated (solid) x, z and φ of a `dcm sim` run.
pub fn sim_overlay(summary: &dcm_server::sim::SimSummary, path: &Path) -> Result<(), String> {
    load_font()?;
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (1000, 900)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(
            &format!(
                "{} — {} in {}: planned (thin) and simulated (thick)",
                summary.task, summary.mode, summary.backend
            ),
            ("sans-serif", 20),
        )?;
        let panels = root.split_evenly((3, 1));
        let t: Vec<f64> = summary.trace.iter().map(|s| s.t).collect();
        let (t0, t1) = (t.first().copied().unwrap_or(0.0), t.last().copied().unwrap_or(1.0));
        let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
        let names = [("x", "m", 1.0), ("z", "m", 1.0), ("φ", "°", 180.0 / std::f64::consts::PI)];
        for (d, (name, unit, scale)) in names.iter().enumerate() {
            let planned: Vec<f64> = summary.trace.iter().map(|s| s.planned[d] * scale).collect();
            let simulated: Vec<f64> = summary.trace.iter().map(|s| s.simulated[d] * scale).collect();
            let lo = planned.iter().chain(&simulated).copied().fold(f64::INFINITY, f64::min);
            let hi = planned.iter().chain(&simulated).copied().fold(f64::NEG_INFINITY, f64::max);
            let pad = ((hi - lo) * 0.1).max(1e-3);
            let mut chart = ChartBuilder::on(&panels[d])
                .caption(format!("object {name}"), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(55)
                .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))?;
            chart.configure_mesh().x_desc("t (s)").y_desc(*unit).draw()?;
            let colour = ARM_COLOURS[d % 2];
            chart
                .draw_series(LineSeries::new(t.iter().copied().zip(planned), colour.mix(0.6).stroke_width(1)))?
                .label("planned")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.mix(0.6).stroke_width(1)));
            chart
                .draw_series(LineSeries::new(t.iter().copied().zip(simulated), colour.stroke_width(3)))?
                .label("simulated")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3)));
            chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| format!("{}: cannot draw the plot: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_title_names_every_segment_of_a_many_segment_plan() {
        let mut plan = Plan {
            format_version: dcm_core::plan::PLAN_FORMAT_VERSION,
            task: "scenario/variant".into(),
            object: String::new(),
            end_effectors: Vec::new(),
            knots: Vec::new(),
            phases: Vec::new(),
            structure: dcm_core::Structure { rows: Vec::new() },
            segments: Vec::new(),
        };
        assert_eq!(title(&plan), "scenario/variant");
        let segment = |name: &str| dcm_core::plan::Segment {
            primitive: dcm_core::plan::SegmentKind::parse(name).expect("a segment kind"),
            start: 0.0,
            end: 1.0,
            origin: dcm_core::plan::SegmentOrigin::Hold,
        };
        plan.segments = vec![segment("Cnt&Cnt")];
        assert_eq!(title(&plan), "scenario/variant — Cnt&Cnt");
        plan.segments = ["Cnt2Sw&Cnt", "Sw2Cnt&Cnt", "Cnt&Cnt"].map(segment).to_vec();
        assert_eq!(title(&plan), "scenario/variant — 3 segments: Cnt2Sw&Cnt → Sw2Cnt&Cnt → Cnt&Cnt");
        plan.segments = (0..8).map(|_| segment("Cnt&Cnt")).collect();
        assert!(title(&plan).ends_with("Cnt&Cnt → … (2 more)"), "{}", title(&plan));
    }
}

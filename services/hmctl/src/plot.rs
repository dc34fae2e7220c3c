//! `hmctl plot`: the seed's scaled-against-non-scaled velocity plots (Figures C-1 to C-14)
//! from a recording, as SVG.
//!
//! `velocity.svg`: per axis, the operator's twist (non-scaled, from `hmctr/master/state`)
//! and the assisted twist (scaled, `hmctr/assist/twist`). When the recording holds a planar or
//! linear definition the axes are the constraint frame's, as in the seed's figures (the
//! normal of the plane is Z); otherwise the world's. `distance.svg` (planar/linear only):
//! the tool's distance from the plane or line over the run.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use hmctr_assist::AssistChain;
use hmctr_record::Recording;
use nalgebra::Vector3;
use plotters::prelude::*;
use shared_types::{assist_fn, AssistConfig, AssistedTwist, MasterState, ServoState};

/// Series of one axis: (t s, value).
type Series = Vec<(f64, f64)>;

fn err<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow!("{what}: {e}")
}

/// What `plot` made, and what it could not make for want of data (each note says what is
/// missing and how to record it).
pub struct Plotted {
    pub written: Vec<PathBuf>,
    pub notes: Vec<String>,
}

/// Renders the plots of `file` into `out`.
pub fn plot(file: &Path, out: &Path) -> anyhow::Result<Plotted> {
    let rec = Recording::load(file)?;
    let master = rec.samples::<MasterState>()?;
    let assisted = rec.samples::<AssistedTwist>()?;
    let servo = rec.samples::<ServoState>()?;
    let configs = rec.samples::<AssistConfig>()?;
    if master.is_empty() && assisted.is_empty() {
        return Err(anyhow!(
            "{}: no operator or assisted twists recorded (record while the operator teleoperates)",
            file.display()
        ));
    }
    std::fs::create_dir_all(out).map_err(err(&out.display().to_string()))?;
    // The last constraining definition, with the tool where it was when the definition came.
    let constraint = configs
        .iter()
        .rev()
        .find(|(_, c)| c.functions & (assist_fn::PLANAR | assist_fn::LINEAR) != 0)
        .and_then(|(t, c)| {
            let mip = servo
                .iter()
                .find(|(ts, _)| ts >= t)
                .or(servo.last())
                .map(|(_, s)| s.tool_position)?;
            AssistChain::from_config(c, mip)
                .ok()
                .map(|chain| (*c, chain))
        });
    let to_axes = |t: &[f64; 6]| -> [f64; 6] {
        match &constraint {
            Some((_, chain)) => {
                let f = chain.frame();
                let v = f.to_constraint(&Vector3::new(t[0], t[1], t[2]));
                let w = f.to_constraint(&Vector3::new(t[3], t[4], t[5]));
                [v.x, v.y, v.z, w.x, w.y, w.z]
            }
            None => *t,
        }
    };
    let secs = |ns: u64| ns as f64 / 1e9;
    let mut non_scaled: [Series; 6] = Default::default();
    for (t, m) in &master {
        for (axis, v) in to_axes(&m.twist).into_iter().enumerate() {
            non_scaled[axis].push((secs(*t), v));
        }
    }
    let mut scaled: [Series; 6] = Default::default();
    for (t, a) in &assisted {
        for (axis, v) in to_axes(&a.twist).into_iter().enumerate() {
            scaled[axis].push((secs(*t), v));
        }
    }
    let frame = if constraint.is_some() {
        "constraint frame"
    } else {
        "world frame"
    };
    let mut written = Vec::new();
    let mut notes = Vec::new();
    if constraint.is_none() {
        notes.push(format!(
            "{}: no planar or linear assist definition recorded (hmctr/assist/config): \
             velocity.svg is in the world frame and distance.svg is not drawn; record while \
             a plane or line is in force",
            file.display()
        ));
    } else if servo.is_empty() {
        notes.push(format!(
            "{}: no servo state recorded (hmctr/servo/state): distance.svg is not drawn",
            file.display()
        ));
    }
    let velocity = out.join("velocity.svg");
    velocity_figure(&velocity, frame, &non_scaled, &scaled)?;
    written.push(velocity);
    if let (Some((cfg, chain)), false) = (&constraint, servo.is_empty()) {
        let mut d: Series = Vec::new();
        for (t, s) in servo.iter().step_by(10) {
            let p = s.tool_position;
            let dist = if cfg.functions & assist_fn::PLANAR != 0 {
                chain
                    .planar()
                    .map(|pa| pa.signed_distance(p))
                    .unwrap_or(0.0)
            } else {
                chain.linear().map(|la| la.distance(p)).unwrap_or(0.0)
            };
            d.push((secs(*t), dist * 1e3));
        }
        let what = if cfg.functions & assist_fn::PLANAR != 0 {
            "Tool distance from the constraint plane"
        } else {
            "Tool distance from the constraint line"
        };
        let distance = out.join("distance.svg");
        line_figure(&distance, what, "mm", &d)?;
        written.push(distance);
    }
    Ok(Plotted { written, notes })
}

/// The axes' ranges for `series`: time as recorded; values padded by a twelfth of their
/// span below and `headroom` of it above (room for a legend that then covers no data). A flat
/// signal gets a span of its own (a tenth of its value, at least 0.01) so its ticks read as
/// numbers, not as 1e-6 steps around it (issue #17).
fn range(series: &[&Series], headroom: f64) -> (f64, f64, f64, f64) {
    let (mut t0, mut t1, mut lo, mut hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in series {
        for &(t, v) in s.iter() {
            t0 = t0.min(t);
            t1 = t1.max(t);
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if t0 > t1 {
        return (0.0, 1.0, -1.0, 1.0);
    }
    let span = hi - lo;
    let (below, above) = if span > 1e-9 {
        (span / 12.0, span * headroom.max(1.0 / 12.0))
    } else {
        let half = (hi.abs() * 0.1).max(0.01);
        (half, half * (1.0 + 2.0 * headroom))
    };
    (t0, t1.max(t0 + 1e-3), lo - below, hi + above)
}

/// Headroom above the data for the velocity panels' legend (upper right).
const LEGEND_HEADROOM: f64 = 0.45;
/// Room under a chart for the tick labels and the `t (s)` caption below them.
const X_LABEL_AREA: u32 = 44;

fn velocity_figure(
    path: &Path,
    frame: &str,
    non_scaled: &[Series; 6],
    scaled: &[Series; 6],
) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(err("plot"))?;
    let root = root
        .titled(
            &format!("Scaled (assisted) against non-scaled (operator) velocity, {frame}"),
            ("sans-serif", 22),
        )
        .map_err(err("plot"))?;
    let names = [
        "Vx (m/s)",
        "Vy (m/s)",
        "Vz (m/s)",
        "Wx (rad/s)",
        "Wy (rad/s)",
        "Wz (rad/s)",
    ];
    let panels = root.split_evenly((3, 2));
    for (i, panel) in panels.iter().enumerate() {
        // Left column linear, right column angular.
        let axis = (i % 2) * 3 + i / 2;
        let (t0, t1, lo, hi) = range(&[&non_scaled[axis], &scaled[axis]], LEGEND_HEADROOM);
        let mut chart = ChartBuilder::on(panel)
            .caption(names[axis], ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(56)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(err("plot"))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .light_line_style(WHITE)
            .draw()
            .map_err(err("plot"))?;
        chart
            .draw_series(LineSeries::new(non_scaled[axis].iter().copied(), &BLUE))
            .map_err(err("plot"))?
            .label("non-scaled")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
        chart
            .draw_series(LineSeries::new(
                scaled[axis].iter().copied(),
                RED.stroke_width(2),
            ))
            .map_err(err("plot"))?
            .label("scaled")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err("plot"))?;
    }
    root.present().map_err(err(&path.display().to_string()))
}

fn line_figure(path: &Path, title: &str, unit: &str, s: &Series) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1000, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(err("plot"))?;
    let (t0, t1, lo, hi) = range(&[s], 0.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(err("plot"))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(unit)
        .draw()
        .map_err(err("plot"))?;
    chart
        .draw_series(LineSeries::new(s.iter().copied(), RED.stroke_width(2)))
        .map_err(err("plot"))?;
    root.present().map_err(err(&path.display().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_signal_gets_a_readable_span_and_the_legend_room_above_the_data() {
        let flat: Series = (0..10).map(|i| (i as f64, 0.0)).collect();
        let (_, _, lo, hi) = range(&[&flat], 0.0);
        assert!(hi - lo >= 0.02, "{lo}..{hi}");
        let flat_at: Series = (0..10).map(|i| (i as f64, 3.0)).collect();
        let (_, _, lo, hi) = range(&[&flat_at], 0.0);
        assert!(lo < 3.0 && hi > 3.0 && hi - lo >= 0.5, "{lo}..{hi}");
        let ramp: Series = (0..=10).map(|i| (i as f64, i as f64)).collect();
        let (_, _, lo, hi) = range(&[&ramp], LEGEND_HEADROOM);
        // The data fill the lower part only: the upper right holds the legend.
        assert!((10.0 - lo) / (hi - lo) < 0.75, "{lo}..{hi}");
    }
}

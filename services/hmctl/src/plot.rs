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

/// Renders the plots of `file` into `out`; returns the files written.
pub fn plot(file: &Path, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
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
    let velocity = out.join("velocity.svg");
    velocity_figure(&velocity, frame, &non_scaled, &scaled)?;
    written.push(velocity);
    if let Some((cfg, chain)) = &constraint {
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
    Ok(written)
}

fn range(series: &[&Series]) -> (f64, f64, f64, f64) {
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
    let pad = ((hi - lo) * 0.08).max(1e-6);
    (t0, t1.max(t0 + 1e-3), lo - pad, hi + pad)
}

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
        let (t0, t1, lo, hi) = range(&[&non_scaled[axis], &scaled[axis]]);
        let mut chart = ChartBuilder::on(panel)
            .caption(names[axis], ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(28)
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
    let (t0, t1, lo, hi) = range(&[s]);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(30)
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

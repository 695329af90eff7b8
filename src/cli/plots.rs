//! `--report DIR`: report.json, three SVG plots and report.html (offline, no scripts).

use super::CliError;
use super::fit::Outcome;
use super::output;
use nlls::Report;
use plotters::prelude::*;
use serde_json::json;
use std::path::Path;

/// At most this many points in the by-row plot; beyond, each bucket shows its largest norm.
const MAX_ROW_POINTS: usize = 20_000;

fn plot_error(e: impl std::fmt::Display) -> CliError {
    CliError::Failed(format!("cannot draw the report: {e}"))
}

/// Creates the report folder, writes `doc` with the iteration records (of `report`, if there
/// was a solve) as report.json, and returns the writer of the folder's other files.
pub fn start_report<'a>(
    dir: &'a Path,
    mut doc: serde_json::Value,
    report: Option<&Report>,
) -> Result<impl Fn(&str, &str) -> Result<(), CliError> + 'a, CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::BadInput(format!("{}: cannot create: {e}", dir.display())))?;
    doc["iteration_records"] = report.map_or(serde_json::json!([]), iterations_json);
    let write_file = move |name: &str, text: &str| {
        std::fs::write(dir.join(name), text).map_err(|e| {
            CliError::Failed(format!("{}: cannot write: {e}", dir.join(name).display()))
        })
    };
    write_file(
        "report.json",
        &serde_json::to_string_pretty(&doc).expect("JSON"),
    )?;
    Ok(write_file)
}

/// The units of residual norms, as plotted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// Metres, plotted in mm.
    Metre,
    /// Pixels.
    Pixel,
    /// Multiples of each row's σ.
    Sigma,
}

impl Unit {
    fn label(self) -> &'static str {
        match self {
            Unit::Metre => "mm",
            Unit::Pixel => "px",
            Unit::Sigma => "σ",
        }
    }
    fn factor(self) -> f64 {
        match self {
            Unit::Metre => 1e3,
            Unit::Pixel | Unit::Sigma => 1.0,
        }
    }
}

/// Writes the report folder.
pub fn write(dir: &Path, o: &Outcome, total_seconds: f64) -> Result<(), CliError> {
    let mut doc = output::json(o, total_seconds);
    doc["row_residuals"] = json!(o.solution.block_norms);
    let write_file = start_report(dir, doc, Some(&o.solution.report))?;
    let outliers = o.solution.outlier_rows();
    write_file("cost.svg", &cost_plot(&o.solution.report)?)?;
    let unit = if o.weighted { Unit::Sigma } else { Unit::Metre };
    write_file(
        "residual_histogram.svg",
        &histogram(&o.solution.block_norms, unit)?,
    )?;
    write_file(
        "residuals_by_row.svg",
        &by_row(&o.solution.block_norms, &outliers, unit)?,
    )?;
    write_file("report.html", &html(o, total_seconds))?;
    Ok(())
}

/// The iteration log as JSON records.
pub fn iterations_json(report: &Report) -> serde_json::Value {
    json!(report
        .iterations
        .iter()
        .map(|r| json!({
            "iteration": r.iteration, "cost": r.cost, "cost_change": r.cost_change,
            "gradient_max_norm": r.gradient_max_norm, "step_norm": r.step_norm, "damping": r.damping,
            "gain_ratio": r.gain_ratio, "accepted": r.accepted, "iteration_seconds": r.iteration_time.as_secs_f64(),
        }))
        .collect::<Vec<_>>())
}

/// The cost per iteration, log scale.
pub fn cost_plot(r: &Report) -> Result<String, CliError> {
    let mut costs = vec![r.initial_cost];
    costs.extend(r.iterations.iter().map(|i| i.cost));
    let floor = costs
        .iter()
        .copied()
        .filter(|c| *c > 0.0)
        .fold(f64::INFINITY, f64::min);
    let floor = if floor.is_finite() { floor } else { 1e-300 };
    let pts: Vec<(f64, f64)> = costs
        .iter()
        .enumerate()
        .map(|(i, c)| (i as f64, c.max(floor)))
        .collect();
    let hi = pts.iter().map(|p| p.1).fold(floor, f64::max);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("cost ½Σρ(‖r‖²) per iteration", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(72)
            .build_cartesian_2d(
                0.0..(pts.len().max(2) - 1) as f64,
                (floor * 0.5..hi * 2.0).log_scale(),
            )
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("iteration")
            .y_desc("cost")
            .draw()
            .map_err(plot_error)?;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), &BLUE))
            .map_err(plot_error)?;
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The histogram of the residual-block norms.
pub fn histogram(norms: &[f64], unit: Unit) -> Result<String, CliError> {
    let (label, factor) = (unit.label(), unit.factor());
    let bins = 40;
    let max = norms.iter().copied().fold(0.0, f64::max).max(1e-300);
    let mut counts = vec![0usize; bins];
    for &v in norms {
        counts[((v / max * bins as f64) as usize).min(bins - 1)] += 1;
    }
    let top = *counts.iter().max().unwrap_or(&1) as f64;
    let width = max * factor / bins as f64;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("row residual norm ‖r_i‖", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..max * factor, 0.0..top * 1.05)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc(label)
            .y_desc("rows")
            .draw()
            .map_err(plot_error)?;
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                Rectangle::new(
                    [(i as f64 * width, 0.0), ((i + 1) as f64 * width, c as f64)],
                    BLUE.mix(0.6).filled(),
                )
            }))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Each row's residual norm in data order, the outlier rows in red.
pub fn by_row(norms: &[f64], outliers: &[usize], unit: Unit) -> Result<String, CliError> {
    let (label, factor) = (unit.label(), unit.factor());
    let n = norms.len();
    let bucket = n.div_ceil(MAX_ROW_POINTS).max(1);
    // The largest norm of each bucket: the envelope keeps every spike visible.
    let pts: Vec<(f64, f64)> = norms
        .chunks(bucket)
        .enumerate()
        .map(|(k, c)| {
            let (j, v) = c
                .iter()
                .enumerate()
                .fold((0, f64::MIN), |a, (j, &v)| if v > a.1 { (j, v) } else { a });
            ((k * bucket + j) as f64, v * factor)
        })
        .collect();
    let bad: Vec<(f64, f64)> = outliers
        .iter()
        .take(MAX_ROW_POINTS)
        .map(|&i| (i as f64, norms[i] * factor))
        .collect();
    let max = norms.iter().copied().fold(0.0, f64::max).max(1e-300) * factor;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "row residual norm by row (outliers in red)",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..n.max(2) as f64, 0.0..max * 1.05)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("row")
            .y_desc(label)
            .draw()
            .map_err(plot_error)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Circle::new(*p, 2, BLUE.mix(0.5).filled())),
            )
            .map_err(plot_error)?;
        chart
            .draw_series(bad.iter().map(|p| Circle::new(*p, 3, RED.filled())))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// `s` with HTML's special characters escaped.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn html(o: &Outcome, total_seconds: f64) -> String {
    let summary = escape(&output::human(o, total_seconds));
    let log = escape(&o.solution.report.to_string());
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>nlls report: {problem}</title>
<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto}} pre{{background:#f5f5f5;padding:1em;overflow-x:auto}} img{{max-width:100%}}</style>
</head><body>
<h1>nlls fit: {problem}</h1>
<h2>Result</h2><pre>{summary}</pre>
<h2>Cost per iteration</h2><img src="cost.svg" alt="cost per iteration">
<h2>Row residuals</h2><img src="residual_histogram.svg" alt="histogram of row residuals">
<img src="residuals_by_row.svg" alt="row residual by row">
<h2>Iteration log</h2><pre>{log}</pre>
<p>All numbers: <a href="report.json">report.json</a>.</p>
</body></html>
"#,
        problem = o.problem
    )
}

/// A report folder of a kind with no plots of its own: report.json (`doc`), cost.svg and a
/// report.html with the summary, the cost plot and the iteration log.
pub fn write_basic(
    dir: &Path,
    kind: &str,
    doc: serde_json::Value,
    summary: &str,
    report: &Report,
) -> Result<(), CliError> {
    let write_file = start_report(dir, doc, Some(report))?;
    write_file("cost.svg", &cost_plot(report)?)?;
    let (summary, log) = (escape(summary), escape(&report.to_string()));
    write_file(
        "report.html",
        &format!(
            r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>nlls report: {kind}</title>
<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto}} pre{{background:#f5f5f5;padding:1em;overflow-x:auto}} img{{max-width:100%}}</style>
</head><body>
<h1>nlls fit: {kind}</h1>
<h2>Result</h2><pre>{summary}</pre>
<h2>Cost per iteration</h2><img src="cost.svg" alt="cost per iteration">
<h2>Iteration log</h2><pre>{log}</pre>
<p>All numbers: <a href="report.json">report.json</a>.</p>
</body></html>
"#
        ),
    )
}

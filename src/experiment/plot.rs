//! SVG figures (plotters): allocation curves, grid-search results, reward and rollouts vs
//! step with a band over seeds, and trajectories over the field.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::grid::CurveResult;
use crate::planner::allocation::{AllocationMode, RolloutAllocation};

/// A plotting error, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    pub path: String,
    pub message: String,
}

fn err(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Blue (low) to red (high) for t ∈ [0, 1].
fn heat(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let hsl = HSLColor(0.66 * (1.0 - t), 0.85, 0.45);
    let (r, g, b) = hsl.rgb();
    RGBColor(r, g, b)
}

/// Cumulative planned rollouts after each step of an episode without commitment.
pub fn cumulative_allocation(
    alpha: f64,
    beta: f64,
    steps: u32,
    total: u32,
    actions: usize,
) -> Vec<f64> {
    let alloc = RolloutAllocation::Beta {
        alpha,
        beta,
        mode: AllocationMode::CarryOver,
    };
    let mut used = 0.0;
    std::iter::once(0.0)
        .chain(alloc.schedule(steps, total, actions).into_iter().map(|n| {
            used += f64::from(n);
            used
        }))
        .collect()
}

/// The chart of one figure: a white 720 × 480 SVG with a title, a mesh and axis labels,
/// x from 0 and y in `0..y_max` (both f64).
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Refuses an axis bound that is not a finite number: plotters' search for tick marks
/// never ends on an infinite range (`plot` spun forever on a sweep whose rewards' std
/// overflowed to ∞).
fn finite_axis(path: &Path, axis: &str, lo: f64, hi: f64) -> Result<(), PlotError> {
    if [lo, hi, hi - lo].iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    Err(PlotError {
        path: path.display().to_string(),
        message: format!(
            "the {axis} axis would span {lo:e} to {hi:e}, beyond what can be drawn (a value, or its mean ± std over seeds, overflows the floating-point range)"
        ),
    })
}

/// The least and greatest of `values` (from f64::MAX and f64::MIN); NaN if any value is
/// NaN, which min and max would skip and the range check must see.
fn extent(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values.into_iter().fold((f64::MAX, f64::MIN), |(a, b), v| {
        if v.is_nan() || a.is_nan() {
            (f64::NAN, f64::NAN)
        } else {
            (a.min(v), b.max(v))
        }
    })
}

/// `lo..hi` widened on both sides by `frac` of its span (at least `min_pad`; when that
/// is lost in rounding, as around 1e200, by a billionth of the values' magnitude), and
/// checked to be finite ([`finite_axis`]).
fn padded_range(
    path: &Path,
    axis: &str,
    (lo, hi): (f64, f64),
    frac: f64,
    min_pad: f64,
) -> Result<std::ops::Range<f64>, PlotError> {
    finite_axis(path, axis, lo, hi)?;
    let pad = ((hi - lo) * frac).max(min_pad);
    let (mut a, mut b) = (lo - pad, hi + pad);
    if b <= a {
        let pad = lo.abs().max(hi.abs()) * 1e-9;
        (a, b) = (lo - pad, hi + pad);
    }
    finite_axis(path, axis, a, b)?;
    Ok(a..b)
}

fn step_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    x_max: f64,
    y_max: f64,
    y_desc: &str,
) -> Result<Chart<'a, 'b>, PlotError> {
    let e = err(path);
    finite_axis(path, "step", 0.0, x_max)?;
    finite_axis(path, y_desc, 0.0, y_max)?;
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..x_max, 0f64..y_max)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(y_desc)
        .draw()
        .map_err(|x| e(&x))?;
    Ok(chart)
}

/// Draws the series' legend (upper left) and writes the file.
fn finish_with_legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    root: &DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    path: &Path,
) -> Result<(), PlotError> {
    let e = err(path);
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

/// Fig. 2a: the cumulative allocation of every searched curve.
pub fn allocation_curves(
    path: &Path,
    curves: &[(f64, f64)],
    steps: u32,
    total: u32,
    actions: usize,
) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    let mut chart = step_chart(
        &root,
        path,
        "Rollout allocation curves searched (cumulative)",
        steps as f64,
        total as f64 * 1.05,
        "rollouts used",
    )?;
    for (i, &(a, b)) in curves.iter().enumerate() {
        let ys = cumulative_allocation(a, b, steps, total, actions);
        let c = heat(i as f64 / curves.len().max(2) as f64);
        chart
            .draw_series(LineSeries::new(
                ys.iter().enumerate().map(|(x, &y)| (x as f64, y)),
                c.stroke_width(1),
            ))
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

/// Fig. 2b: the best `top` curves and the linear one, coloured by mean final reward.
pub fn grid_results(
    path: &Path,
    ranked: &[CurveResult],
    top: usize,
    steps: u32,
    total: u32,
    actions: usize,
) -> Result<(), PlotError> {
    let e = err(path);
    let mut shown: Vec<&CurveResult> = ranked.iter().take(top).collect();
    if let Some(lin) = ranked.iter().find(|c| c.alpha == 1.0 && c.beta == 1.0) {
        if !shown.iter().any(|c| std::ptr::eq(*c, lin)) {
            shown.push(lin);
        }
    }
    let lo = shown.iter().map(|c| c.mean).fold(f64::INFINITY, f64::min);
    let hi = shown
        .iter()
        .map(|c| c.mean)
        .fold(f64::NEG_INFINITY, f64::max);
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    let mut chart = step_chart(
        &root,
        path,
        "Best allocation curves, coloured by mean final reward",
        steps as f64,
        total as f64 * 1.05,
        "rollouts used",
    )?;
    for c in shown {
        let ys = cumulative_allocation(c.alpha, c.beta, steps, total, actions);
        let colour = heat(if hi > lo {
            (c.mean - lo) / (hi - lo)
        } else {
            1.0
        });
        chart
            .draw_series(LineSeries::new(
                ys.iter().enumerate().map(|(x, &y)| (x as f64, y)),
                colour.stroke_width(3),
            ))
            .map_err(|x| e(&x))?
            .label(format!(
                "α={} β={}: {:.2} ± {:.2}",
                c.alpha, c.beta, c.mean, c.std
            ))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            });
    }
    finish_with_legend(&mut chart, &root, path)
}

/// Figs. 3–4: mean ± std over seeds of a per-step series, one line and band per method.
pub fn band(
    path: &Path,
    title: &str,
    y_desc: &str,
    methods: &[(String, Vec<Vec<f64>>)],
) -> Result<(), PlotError> {
    let e = err(path);
    let len = methods
        .iter()
        .flat_map(|(_, s)| s.iter().map(Vec::len))
        .max()
        .unwrap_or(1);
    let ymax = methods
        .iter()
        .flat_map(|(_, s)| s.iter().flatten())
        .fold(0f64, |a, &b| a.max(b))
        * 1.1;
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    let mut chart = step_chart(&root, path, title, len as f64, ymax.max(1e-9), y_desc)?;
    for (k, (name, seeds)) in methods.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let steps = seeds.iter().map(Vec::len).min().unwrap_or(0);
        let stats: Vec<(f64, f64)> = (0..steps)
            .map(|i| crate::stats::mean_std(seeds.iter().map(move |s| s[i])))
            .collect();
        let upper: Vec<(f64, f64)> = stats
            .iter()
            .enumerate()
            .map(|(i, (m, s))| (i as f64, m + s))
            .collect();
        let lower: Vec<(f64, f64)> = stats
            .iter()
            .enumerate()
            .rev()
            .map(|(i, (m, s))| (i as f64, m - s))
            .collect();
        let poly: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                poly,
                colour.mix(0.2).filled(),
            )))
            .map_err(|x| e(&x))?;
        chart
            .draw_series(LineSeries::new(
                stats.iter().enumerate().map(|(i, (m, _))| (i as f64, *m)),
                colour.stroke_width(2),
            ))
            .map_err(|x| e(&x))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    finish_with_legend(&mut chart, &root, path)
}

/// A trajectories panel: its title and each robot's path of grid (x, y) cells.
pub type Panel = (String, Vec<Vec<(u32, u32)>>);

/// Figs. 1a/5: trajectories (grid x, y) over a background field, one panel per method,
/// each panel one path per robot (one robot's in black, a fleet's each in its own
/// colour). `field[iy][ix]` is drawn as a heat map, and the cells where `blocked[iy][ix]`
/// (empty: none) in dark grey.
pub fn trajectories(
    path: &Path,
    field: &[Vec<f64>],
    blocked: &[Vec<bool>],
    panels: &[Panel],
) -> Result<(), PlotError> {
    let e = err(path);
    let ny = field.len();
    let nx = field.first().map_or(0, Vec::len);
    let lo = field
        .iter()
        .flatten()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let hi = field
        .iter()
        .flatten()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max);
    let root = SVGBackend::new(path, (460 * panels.len().max(1) as u32, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, (name, paths)) in areas.iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(30)
            .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x cell")
            .y_desc("y cell")
            .draw()
            .map_err(|x| e(&x))?;
        chart
            .draw_series(field.iter().enumerate().flat_map(|(iy, row)| {
                row.iter().enumerate().map(move |(ix, &v)| {
                    let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
                    let colour = match blocked.get(iy).and_then(|r| r.get(ix)) {
                        Some(true) => RGBColor(70, 70, 70).filled(),
                        _ => heat(t).mix(0.6).filled(),
                    };
                    Rectangle::new(
                        [(ix as f64, iy as f64), (ix as f64 + 1.0, iy as f64 + 1.0)],
                        colour,
                    )
                })
            }))
            .map_err(|x| e(&x))?;
        for (r, cells) in paths.iter().enumerate() {
            let colour = match paths.len() {
                1 => BLACK.to_rgba(),
                _ => Palette99::pick(r).to_rgba(),
            };
            chart
                .draw_series(LineSeries::new(
                    cells.iter().map(|&(x, y)| (x as f64 + 0.5, y as f64 + 0.5)),
                    colour.stroke_width(2),
                ))
                .map_err(|x| e(&x))?;
            if let Some(&(x, y)) = cells.first() {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x as f64 + 0.5, y as f64 + 0.5),
                        5,
                        colour.filled(),
                    )))
                    .map_err(|x| e(&x))?;
            }
        }
    }
    root.present().map_err(|x| e(&x))
}

/// A sweep's metric against one swept key: mean with ± std error bars per value.
/// `points` = (value, mean, std), sorted by value.
pub fn metric_vs_key(
    path: &Path,
    key: &str,
    metric: &str,
    points: &[(f64, f64, f64)],
) -> Result<(), PlotError> {
    let e = err(path);
    let (x0, x1) = extent(points.iter().map(|p| p.0));
    let x = padded_range(path, key, (x0, x1), 0.05, 1e-9)?;
    let (y0, _) = extent(points.iter().map(|p| p.1 - p.2));
    let (_, y1) = extent(points.iter().map(|p| p.1 + p.2));
    let y = padded_range(path, metric, (y0, y1), 0.08, 1e-9)?;
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{metric} vs {key} (mean ± std)"),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc(key)
        .y_desc(metric)
        .draw()
        .map_err(|x| e(&x))?;
    let colour = Palette99::pick(0).to_rgba();
    chart
        .draw_series(points.iter().map(|&(x, m, s)| {
            PathElement::new(vec![(x, m - s), (x, m + s)], colour.stroke_width(2))
        }))
        .map_err(|x| e(&x))?;
    chart
        .draw_series(
            points
                .iter()
                .map(|&(x, m, _)| Circle::new((x, m), 4, colour.filled())),
        )
        .map_err(|x| e(&x))?;
    chart
        .draw_series(LineSeries::new(
            points.iter().map(|&(x, m, _)| (x, m)),
            colour.stroke_width(2),
        ))
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

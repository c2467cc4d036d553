//! `gascn-cli plot`: training and validation curves of one or more runs to PNG (the paper's
//! Fig. 6; several runs on one chart compare the ablation variants).
//!
//! Text is drawn with DejaVu Sans, bundled in the binary (`assets/DejaVuSans.ttf`, licence
//! beside it) and registered with plotters' `ab_glyph` backend, so the charts look the same on
//! machines without system fonts.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, bail, Context, Result};
use gascn_core::train::log::{read_log, run_label, RunLog, LOG_FILE};
use image::ImageEncoder;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::PlotArgs;

/// Size in pixels of `train_loss.png`.
pub(super) const LOSS_SIZE: (u32, u32) = (1000, 600);
/// Size in pixels of `val_metrics.png` (two panels side by side).
pub(super) const VAL_SIZE: (u32, u32) = (1400, 560);

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";
/// The split whose evaluations `val_metrics.png` shows.
const VAL_SPLIT: &str = "val";
/// CD-L1 is shown ×1e3, as in the paper's tables.
const CD_L1_SCALE: f64 = 1e3;

/// Line colours, one per run in turn (Tableau 10).
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// One run folder, read.
struct Run {
    label: String,
    log: RunLog,
}

fn register_bundled_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if !ok {
        bail!("the bundled font DejaVuSans.ttf could not be loaded");
    }
    Ok(())
}

fn drawing<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("cannot draw the chart: {e}")
}

fn read_run(dir: &Path) -> Result<Run> {
    if let Err(e) = std::fs::metadata(dir) {
        return Err(gascn_core::Error::io(dir, e).into());
    }
    if !dir.is_dir() {
        bail!(
            "{}: not a folder (expected a run folder holding {LOG_FILE})",
            dir.display()
        );
    }
    let path = dir.join(LOG_FILE);
    if !path.is_file() {
        bail!(
            "{}: no {LOG_FILE} (is this a training run folder?)",
            dir.display()
        );
    }
    let log = read_log(&path)?;
    if let Some(line) = log.truncated_line {
        eprintln!(
            "warning: {}: line {line} is incomplete (the run stopped while writing it); skipped",
            path.display()
        );
    }
    if log.steps.is_empty() {
        bail!("{}: no step records", path.display());
    }
    Ok(Run {
        label: run_label(dir)?,
        log,
    })
}

/// Trailing moving average over the last `n` points (fewer at the start); `n <= 1` leaves the
/// series as it is.
fn moving_average(points: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    if n <= 1 {
        return points.to_vec();
    }
    let mut sum = 0.0;
    points
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| {
            sum += y;
            if i >= n {
                sum -= points[i - n].1;
            }
            (x, sum / (i + 1).min(n) as f64)
        })
        .collect()
}

/// The smallest and largest of `values`, widened when they coincide.
fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return None;
    }
    Some(if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - pad, hi + pad)
    } else {
        (lo, hi)
    })
}

/// `span` with a margin of `frac` of its width on either side.
fn padded(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let pad = (hi - lo) * frac;
    (lo - pad, hi + pad)
}

/// Decimals for tick labels of an axis spanning `lo..hi`: enough to tell ~5 ticks apart.
fn decimals(lo: f64, hi: f64) -> usize {
    let width = (hi - lo).abs();
    if !(width.is_finite() && width > 0.0) {
        return 3;
    }
    (1.0 - width.log10().floor()).clamp(0.0, 8.0) as usize
}

/// The legend label of each run, made unique with " (2)", " (3)", ... where runs share one.
fn unique_labels(runs: &[Run]) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(runs.len());
    for run in runs {
        let mut label = run.label.clone();
        let mut k = 2;
        while out.contains(&label) {
            label = format!("{} ({k})", run.label);
            k += 1;
        }
        out.push(label);
    }
    out
}

/// Renders into an RGB buffer of `size` with `draw`, encodes it as PNG and writes it
/// atomically to `path`.
fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        draw(&root)?;
        root.present().map_err(drawing)?;
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&rgb, size.0, size.1, image::ExtendedColorType::Rgb8)
        .context("cannot encode the PNG")?;
    gascn_core::io::write_atomic(path, |w| {
        w.write_all(&png)
            .map_err(|e| gascn_core::Error::io(path, e))
    })?;
    Ok(())
}

fn legend_line(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
}

fn draw_loss(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    runs: &[Run],
    labels: &[String],
    smooth: usize,
) -> Result<()> {
    // (step, loss) of each run, non-finite losses (a diverged step) left out.
    let raw: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            r.log
                .steps
                .iter()
                .map(|s| (s.step as f64, s.loss))
                .filter(|(_, y)| y.is_finite())
                .collect()
        })
        .collect();
    if raw.iter().all(Vec::is_empty) {
        bail!("no finite training loss to plot");
    }
    let shown: Vec<Vec<(f64, f64)>> = raw.iter().map(|p| moving_average(p, smooth)).collect();
    let all = || raw.iter().flatten();
    let (x_lo, x_hi) = span(all().map(|p| p.0)).context("no steps")?;
    let (y_lo, y_hi) = span(all().map(|p| p.1)).context("no losses")?;
    // Log scale when every loss is positive and they span more than a decade; the values are
    // drawn as log10 on a linear axis whose labels show 10^v.
    let log_y = y_lo > 0.0 && y_hi / y_lo > 10.0;
    let ty = |y: f64| if log_y { y.log10() } else { y };
    let (y0, y1) = padded(ty(y_lo), ty(y_hi), 0.05);

    let title = if smooth > 1 {
        format!("Training loss (moving average over {smooth} steps)")
    } else {
        "Training loss".to_string()
    };
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FAMILY, 26))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x_lo..x_hi, y0..y1)
        .map_err(drawing)?;
    let y_desc = if log_y { "loss (log scale)" } else { "loss" };
    let places = decimals(y0, y1);
    let y_fmt = |v: &f64| {
        if log_y {
            format!("{:.1e}", 10f64.powf(*v))
        } else {
            format!("{v:.places$}")
        }
    };
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&y_fmt)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 18))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(drawing)?;
    for (i, (raw, shown)) in raw.iter().zip(&shown).enumerate() {
        let color = COLORS[i % COLORS.len()];
        if smooth > 1 {
            // The unsmoothed steps, faint, behind the average.
            chart
                .draw_series(LineSeries::new(
                    raw.iter().map(|&(x, y)| (x, ty(y))),
                    color.mix(0.25).stroke_width(1),
                ))
                .map_err(drawing)?;
        }
        chart
            .draw_series(LineSeries::new(
                shown.iter().map(|&(x, y)| (x, ty(y))),
                color.stroke_width(2),
            ))
            .map_err(drawing)?
            .label(labels[i].as_str())
            .legend(legend_line(color));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FAMILY, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(drawing)?;
    Ok(())
}

/// One validation panel: `metric` of every run against the epoch.
fn draw_val_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    series: &[Vec<(f64, f64)>],
    labels: &[String],
    caption: &str,
    y_desc: &str,
    legend_at: SeriesLabelPosition,
) -> Result<()> {
    let all = || series.iter().flatten();
    let (x_lo, x_hi) = span(all().map(|p| p.0)).context("no evaluations")?;
    let (y_lo, y_hi) = span(all().map(|p| p.1)).context("no evaluations")?;
    let (x0, x1) = padded(x_lo, x_hi, 0.03);
    let (y0, y1) = padded(y_lo, y_hi, 0.08);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FAMILY, 22))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.places$}", places = decimals(y0, y1)))
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 18))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(drawing)?;
    for (i, points) in series.iter().enumerate() {
        if points.is_empty() {
            continue;
        }
        let color = COLORS[i % COLORS.len()];
        chart
            .draw_series(
                LineSeries::new(points.iter().copied(), color.stroke_width(2)).point_size(3),
            )
            .map_err(drawing)?
            .label(labels[i].as_str())
            .legend(legend_line(color));
    }
    chart
        .configure_series_labels()
        .position(legend_at)
        .label_font((FAMILY, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(drawing)?;
    Ok(())
}

/// (epoch, value) of a run's val evaluations, the last one of each epoch, non-finite values
/// left out.
fn per_epoch(
    run: &Run,
    value: impl Fn(&gascn_core::train::log::EvalRecord) -> f64,
) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, f64)> = Vec::new();
    for e in run.log.evals_of(VAL_SPLIT) {
        let (x, y) = (e.epoch as f64, value(e));
        if !y.is_finite() {
            continue;
        }
        match points.iter_mut().find(|p| p.0 == x) {
            Some(p) => p.1 = y,
            None => points.push((x, y)),
        }
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points
}

fn draw_val(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    cd: &[Vec<(f64, f64)>],
    f_score: &[Vec<(f64, f64)>],
    labels: &[String],
) -> Result<()> {
    let root = root
        .titled("Validation metrics", (FAMILY, 26))
        .map_err(drawing)?;
    let panels = root.split_evenly((1, 2));
    draw_val_panel(
        &panels[0],
        cd,
        labels,
        "CD-L1 (lower is better)",
        "val CD-L1 ×1e3",
        SeriesLabelPosition::UpperRight,
    )?;
    draw_val_panel(
        &panels[1],
        f_score,
        labels,
        "F-score (higher is better)",
        "val F-score",
        SeriesLabelPosition::LowerRight,
    )
}

pub(super) fn plot(a: &PlotArgs) -> Result<()> {
    let out_dir: PathBuf = match (&a.out_dir, a.runs.as_slice()) {
        (Some(d), _) => d.clone(),
        (None, [only]) => only.clone(),
        (None, _) => PathBuf::from("."),
    };
    plot_runs(&a.runs, &out_dir, a.smooth)
}

/// Writes `train_loss.png` and `val_metrics.png` comparing `run_dirs` into `out_dir`.
pub(super) fn plot_runs(run_dirs: &[PathBuf], out_dir: &Path, smooth: usize) -> Result<()> {
    register_bundled_font()?;
    let runs = run_dirs
        .iter()
        .map(|d| read_run(d))
        .collect::<Result<Vec<Run>>>()?;
    let labels = unique_labels(&runs);
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create the output folder {}", out_dir.display()))?;

    let loss_path = out_dir.join("train_loss.png");
    write_png(&loss_path, LOSS_SIZE, |root| {
        draw_loss(root, &runs, &labels, smooth)
    })
    .with_context(|| format!("cannot write {}", loss_path.display()))?;
    println!("wrote {}", loss_path.display());

    let cd: Vec<_> = runs
        .iter()
        .map(|r| per_epoch(r, |e| e.cd_l1 * CD_L1_SCALE))
        .collect();
    let f_score: Vec<_> = runs.iter().map(|r| per_epoch(r, |e| e.f_score)).collect();
    for (run, points) in run_dirs.iter().zip(&cd) {
        if points.is_empty() {
            eprintln!(
                "warning: {}: no {VAL_SPLIT} evaluations; not in val_metrics.png",
                run.display()
            );
        }
    }
    if cd.iter().all(Vec::is_empty) {
        eprintln!("warning: no run has {VAL_SPLIT} evaluations yet; val_metrics.png not written");
        return Ok(());
    }
    let val_path = out_dir.join("val_metrics.png");
    write_png(&val_path, VAL_SIZE, |root| {
        draw_val(root, &cd, &f_score, &labels)
    })
    .with_context(|| format!("cannot write {}", val_path.display()))?;
    println!("wrote {}", val_path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_is_trailing() {
        let p = [(0.0, 1.0), (1.0, 3.0), (2.0, 5.0), (3.0, 7.0)];
        assert_eq!(moving_average(&p, 1), p.to_vec());
        assert_eq!(
            moving_average(&p, 2),
            vec![(0.0, 1.0), (1.0, 2.0), (2.0, 4.0), (3.0, 6.0)]
        );
    }

    #[test]
    fn tick_decimals_follow_the_range() {
        assert_eq!(decimals(8.0, 40.0), 0);
        assert_eq!(decimals(0.3, 0.8), 2);
        assert_eq!(decimals(0.0, 5.0), 1);
    }

    #[test]
    fn span_widens_a_single_value() {
        assert_eq!(span([2.0, 2.0].into_iter()), Some((1.8, 2.2)));
        assert_eq!(span(std::iter::empty()), None);
        assert_eq!(span([3.0, 1.0].into_iter()), Some((1.0, 3.0)));
    }
}

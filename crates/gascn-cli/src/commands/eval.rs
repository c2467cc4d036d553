//! `eval`: the per-category metric table of a model (or the trivial baseline) on a dataset
//! split, with optional error heatmaps (the paper's Fig. 7).

use std::path::Path;

use anyhow::{Context, Result};
use gascn_core::chamfer::{CD_L1_DISPLAY_SCALE, CD_L2_DISPLAY_SCALE};
use gascn_core::complete::CompleterOptions;
use gascn_core::data::Split;
use gascn_core::eval::{evaluate, EvalOptions, EvalTable, ObjectEval, Predictor};
use gascn_core::io::write_point_cloud;
use gascn_core::render::{colormap, palette, Coloring, Framing, Image, Layer, RenderConfig};
use gascn_core::{knn, PointCloud};

use super::EvalArgs;

pub(super) fn eval(a: &EvalArgs) -> Result<()> {
    let (dataset, up) = super::open_split(&a.data, &a.split)?;
    let split = dataset.split();
    if let Some(t) = a.threads {
        tch::set_num_threads(i32::try_from(t.max(1)).unwrap_or(i32::MAX));
    }
    let options = CompleterOptions {
        device: a.device.clone(),
        up,
        precision: a.precision.parse()?,
        batch_size: a.batch,
        ..CompleterOptions::default()
    };
    let completer = match (&a.baseline, &a.model) {
        (Some(_), _) => None,
        (None, m) => Some(super::load_completer(m.as_deref(), options)?),
    };
    let predictor = match &completer {
        Some(c) => Predictor::Model(c),
        None => Predictor::Partial(a.points),
    };
    let eval_options = EvalOptions {
        tau: a.tau,
        frame: a.frame.parse()?,
        view: a.view,
        limit: a.limit,
    };
    let total = eval_options
        .limit
        .map_or(dataset.len(), |l| l.min(dataset.len()));
    let bar = super::progress_bar(total as u64, "objects", "", a.json || a.markdown)?;
    if let Some(dir) = &a.heatmap {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let table = evaluate(&dataset, predictor, &eval_options, |o| {
        bar.inc(1);
        if let Some(dir) = &a.heatmap {
            heatmap(dir, o, a.max_distance)
                .map_err(|e| gascn_core::Error::invalid("heatmap", format!("{e:#}")))?;
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let source = match &completer {
        Some(c) => c.name().to_string(),
        None => format!("baseline: the partial, resampled to {} points", a.points),
    };
    if a.json {
        let v = serde_json::json!({
            "model": source,
            "data": a.data,
            "split": split.name(),
            "table": table,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if a.markdown {
        print!("{}", table.to_markdown());
    } else {
        print_text(&table, &source, split);
    }
    for (o, r) in &table.failures {
        eprintln!("not evaluated: {o}: {r}");
    }
    if let Some(dir) = &a.heatmap {
        eprintln!("heatmaps -> {}", dir.display());
    }
    Ok(())
}

fn print_text(t: &EvalTable, source: &str, split: Split) {
    println!(
        "{source} on the {split} split ({} objects, frame {:?})",
        t.overall.objects, t.frame
    );
    println!(
        "{:<20} {:>8} {:>12} {:>12} {:>12}",
        "category",
        "objects",
        "CD-L1 ×1e3",
        "CD-L2 ×1e4",
        format!("F@{}", t.tau)
    );
    let row = |name: &str, m: &gascn_core::eval::MetricMeans| {
        println!(
            "{:<20} {:>8} {:>12.3} {:>12.3} {:>12.3}",
            name,
            m.objects,
            m.cd_l1 * CD_L1_DISPLAY_SCALE,
            m.cd_l2 * CD_L2_DISPLAY_SCALE,
            m.f_score
        );
    };
    for (c, m) in &t.categories {
        row(c, m);
    }
    row("overall", &t.overall);
}

/// Writes `<category>/<model>.ply` (the prediction coloured by each point's distance to the
/// ground truth) and `.png` (partial | heatmap | ground truth).
fn heatmap(dir: &Path, o: &ObjectEval<'_>, max_distance: Option<f32>) -> Result<()> {
    let near = knn::nearest(o.prediction, o.truth)?;
    let d: Vec<f32> = near.distances.iter().map(|&x| x as f32).collect();
    let hi = max_distance.unwrap_or_else(|| {
        // A fixed scale across objects is what makes maps comparable: default 2τ-ish of the
        // truth's size, i.e. 2 % of the ground truth's bounding-box diagonal.
        let (lo, hi) = gascn_core::cloud::bounds(o.truth).unwrap_or(([0.0; 3], [1.0; 3]));
        let diag = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>().sqrt();
        0.02 * diag.max(f32::MIN_POSITIVE)
    });
    let colors: Vec<[u8; 3]> = d
        .iter()
        .map(|&x| colormap((x / hi).clamp(0.0, 1.0)))
        .collect();
    let sub = dir.join(&o.sample.category);
    std::fs::create_dir_all(&sub).with_context(|| format!("cannot create {}", sub.display()))?;
    let normals = match o.completion {
        Some(c) if c.fine.len() == o.prediction.len() => c.normals.clone(),
        _ => None,
    };
    let cloud = PointCloud::new(o.prediction.to_vec(), normals, Some(colors))?;
    write_point_cloud(sub.join(format!("{}.ply", o.sample.model)), &cloud)?;
    let config = RenderConfig {
        width: 320,
        height: 320,
        ..RenderConfig::default()
    };
    let framing = Framing::fit([o.truth, o.prediction])?;
    let panels = [
        gascn_core::render::render(
            &[Layer::solid(o.partial, palette::PARTIAL)],
            &framing,
            &config,
        )?,
        gascn_core::render::render(
            &[Layer {
                points: o.prediction,
                normals: None,
                coloring: Coloring::Scalar {
                    values: &d,
                    lo: 0.0,
                    hi,
                },
            }],
            &framing,
            &config,
        )?,
        gascn_core::render::render(&[Layer::solid(o.truth, palette::TRUTH)], &framing, &config)?,
    ];
    Image::hstack(&panels)?.write_png(sub.join(format!("{}.png", o.sample.model)))?;
    Ok(())
}

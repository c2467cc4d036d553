//! `study registration`: the paper's §6.3 partial-vs-completed registration study.

use anyhow::Result;
use gascn_core::complete::CompleterOptions;
use gascn_core::registration::study::{
    run_study, StudyExample, StudyMeans, StudyOptions, StudyResult,
};
use gascn_core::registration::IcpOptions;
use gascn_core::render::{palette, Framing, Image, Layer, RenderConfig};

use super::StudyRegistrationArgs;

/// MSE shown ×1e4 (cm² for sets in metres), as CD-L2.
const MSE_SCALE: f64 = 1e4;

pub(super) fn registration(a: &StudyRegistrationArgs) -> Result<()> {
    let (dataset, up) = super::open_split(&a.data, &a.split)?;
    let split = dataset.split();
    let copts = CompleterOptions {
        device: a.device.clone(),
        up,
        ..CompleterOptions::default()
    };
    let completer = super::load_completer(a.model.as_deref(), copts)?;
    let options = StudyOptions {
        icp: IcpOptions {
            method: a.method.parse()?,
            max_iterations: a.max_iterations,
            ..IcpOptions::default()
        },
        max_yaw_deg: a.max_yaw,
        max_tilt_deg: a.max_tilt,
        max_shift: a.max_shift,
        seed: a.seed,
        limit: a.limit,
    };
    let total = options
        .limit
        .map_or(dataset.len(), |l| l.min(dataset.len()));
    let bar = super::progress_bar(total as u64, "objects", "", a.json || a.markdown)?;
    // The figure shows the object whose completion helps the most (ties: the first).
    let mut best: Option<(f64, Image)> = None;
    let result = run_study(&dataset, &completer, &options, |ex| {
        bar.inc(1);
        if a.figure.is_some() {
            let gain = ex.object.partial.rotation_deg - ex.object.completed.rotation_deg;
            if best.as_ref().is_none_or(|(g, _)| gain > *g) {
                let img = figure(ex)
                    .map_err(|e| gascn_core::Error::invalid("figure", format!("{e:#}")))?;
                best = Some((gain, img));
            }
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    if let (Some(path), Some((_, img))) = (&a.figure, &best) {
        img.write_png(path)?;
        eprintln!("figure -> {}", path.display());
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else if a.markdown {
        print!("{}", markdown(&result));
    } else {
        println!(
            "{} on the {split} split: {} objects, {} ICP, errors in the dataset's units",
            completer.name(),
            result.overall.objects,
            options.icp.method
        );
        print!("{}", markdown(&result));
    }
    for (o, r) in &result.skipped {
        eprintln!("skipped {o}: {r}");
    }
    Ok(())
}

fn row(name: &str, m: &StudyMeans) -> String {
    format!(
        "| {name} | {} | {:.2} | {:.2} | {:.4} | {:.4} | {:.3} | {:.3} |\n",
        m.objects,
        m.partial.rotation_deg,
        m.completed.rotation_deg,
        m.partial.translation,
        m.completed.translation,
        m.partial.mse * MSE_SCALE,
        m.completed.mse * MSE_SCALE,
    )
}

fn markdown(r: &StudyResult) -> String {
    let mut s = String::from(
        "| category | objects | rotation error ° (partial) | rotation error ° (completed) | translation error (partial) | translation error (completed) | MSE ×1e4 (partial) | MSE ×1e4 (completed) |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (c, m) in &r.categories {
        s.push_str(&row(c, m));
    }
    s.push_str(&row("**overall**", &r.overall));
    s
}

/// Four panels: partials before, partials after ICP, completions before, completions after.
fn figure(ex: &StudyExample<'_>) -> Result<Image> {
    let config = RenderConfig {
        width: 300,
        height: 300,
        ..RenderConfig::default()
    };
    let (ps, pd) = ex.partials;
    let (cs, cd) = ex.completions;
    let ps_after = ex.registrations.0.apply(ps);
    let cs_after = ex.registrations.1.apply(cs);
    let framing = Framing::fit([ps, pd, cs, cd, &ps_after[..], &cs_after[..]])?;
    let pair = |a: &[gascn_core::Point3], b: &[gascn_core::Point3]| {
        gascn_core::render::render(
            &[
                Layer::solid(b, palette::TRUTH),
                Layer::solid(a, palette::PARTIAL),
            ],
            &framing,
            &config,
        )
    };
    let panels = [
        pair(ps, pd)?,
        pair(&ps_after, pd)?,
        pair(cs, cd)?,
        pair(&cs_after, cd)?,
    ];
    Ok(Image::hstack(&panels)?)
}

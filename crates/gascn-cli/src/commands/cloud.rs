//! Commands on point-cloud files: `metrics`, `convert`, `info`.

use anyhow::{Context, Result};
use gascn_core::chamfer::{self, CD_L1_DISPLAY_SCALE, CD_L2_DISPLAY_SCALE};
use gascn_core::io::{self, Format};
use gascn_core::PointCloud;
use std::path::Path;

use super::{ConvertArgs, InfoArgs, MetricsArgs};

pub(super) fn read(path: &Path, format: Option<&str>) -> Result<PointCloud> {
    let cloud = match format {
        Some(f) => io::read_point_cloud_as(path, Format::parse(f)?)?,
        None => io::read_point_cloud(path)?,
    };
    Ok(cloud)
}

pub(super) fn metrics(a: &MetricsArgs) -> Result<()> {
    let pred = read(&a.pred, None)?;
    let gt = read(&a.gt, None)?;
    let m = chamfer::metrics(&pred.points, &gt.points, a.tau)?;
    if a.json {
        let mut v = serde_json::to_value(m)?;
        v["pred"] = a.pred.display().to_string().into();
        v["gt"] = a.gt.display().to_string().into();
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("prediction    {} ({} points)", a.pred.display(), m.n_pred);
        println!("ground truth  {} ({} points)", a.gt.display(), m.n_gt);
        println!("CD-L1 x1e3    {:.4}", m.cd_l1 * CD_L1_DISPLAY_SCALE);
        println!("CD-L2 x1e4    {:.4}", m.cd_l2 * CD_L2_DISPLAY_SCALE);
        println!(
            "F-score@{}  {:.4}  (precision {:.4}, recall {:.4})",
            m.tau, m.f_score, m.precision, m.recall
        );
    }
    Ok(())
}

pub(super) fn convert(a: &ConvertArgs) -> Result<()> {
    let cloud = read(&a.input, a.from.as_deref())?;
    let format = match &a.to {
        Some(f) => Format::parse(f)?,
        None => Format::from_path(&a.output)?,
    };
    io::write_point_cloud_as(&a.output, &cloud, format)?;
    eprintln!(
        "wrote {} points to {} ({})",
        cloud.len(),
        a.output.display(),
        format.name()
    );
    Ok(())
}

pub(super) fn info(a: &InfoArgs) -> Result<()> {
    let cloud = read(&a.file, a.format.as_deref())?;
    let (lo, hi) = cloud.bounds().context("the cloud is empty")?;
    let n = cloud.len() as f64;
    let mut centroid = [0f64; 3];
    for p in &cloud.points {
        for d in 0..3 {
            centroid[d] += f64::from(p[d]) / n;
        }
    }
    let extent: Vec<f32> = (0..3).map(|d| hi[d] - lo[d]).collect();
    let mut attributes = vec!["x,y,z"];
    if cloud.normals.is_some() {
        attributes.push("normals");
    }
    if cloud.colors.is_some() {
        attributes.push("colors");
    }
    if a.json {
        let v = serde_json::json!({
            "file": a.file.display().to_string(),
            "points": cloud.len(),
            "min": lo, "max": hi, "extent": extent, "centroid": centroid,
            "normals": cloud.normals.is_some(), "colors": cloud.colors.is_some(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("file        {}", a.file.display());
        println!("points      {}", cloud.len());
        println!("attributes  {}", attributes.join(", "));
        println!("min         {:.6} {:.6} {:.6}", lo[0], lo[1], lo[2]);
        println!("max         {:.6} {:.6} {:.6}", hi[0], hi[1], hi[2]);
        println!(
            "extent      {:.6} {:.6} {:.6}",
            extent[0], extent[1], extent[2]
        );
        println!(
            "centroid    {:.6} {:.6} {:.6}",
            centroid[0], centroid[1], centroid[2]
        );
    }
    Ok(())
}

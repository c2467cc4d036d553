//! `register`: rigid ICP of one cloud onto another, optionally between their completions.

use anyhow::{Context, Result};
use gascn_core::complete::CompleterOptions;
use gascn_core::io::{read_point_cloud, write_point_cloud};
use gascn_core::registration::{icp, rotate_vectors, IcpOptions};
use gascn_core::{Point3, PointCloud};

use super::RegisterArgs;

pub(super) fn register(a: &RegisterArgs) -> Result<()> {
    let src = read_point_cloud(&a.src)?;
    let dst = read_point_cloud(&a.dst)?;
    let options = IcpOptions {
        method: a.method.parse()?,
        max_iterations: a.max_iterations,
        tolerance: a.tolerance,
        max_distance: a.max_distance,
        trim: a.trim,
        ..IcpOptions::default()
    };
    let start = std::time::Instant::now();
    // With --complete both sides are replaced by their completions (denser, and their
    // overlap is the whole object rather than what both cameras happened to see).
    let (s_pts, d_pts, d_normals): (Vec<Point3>, Vec<Point3>, Option<Vec<Point3>>) = if a.complete {
        let copts = CompleterOptions {
            device: a.device.clone(),
            ..CompleterOptions::default()
        };
        let completer = super::load_completer(a.model.as_deref(), copts)?;
        let cs = completer
            .complete(&src.points)
            .with_context(|| format!("completing {}", a.src.display()))?;
        let cd = completer
            .complete(&dst.points)
            .with_context(|| format!("completing {}", a.dst.display()))?;
        (cs.fine, cd.fine, cd.normals)
    } else {
        (src.points.clone(), dst.points.clone(), dst.normals.clone())
    };
    let r = icp(&s_pts, &d_pts, d_normals.as_deref(), &options)
        .with_context(|| format!("registering {} onto {}", a.src.display(), a.dst.display()))?;
    let seconds = start.elapsed().as_secs_f64();
    if let Some(out) = &a.output {
        let aligned = PointCloud::new(
            r.apply(&src.points),
            src.normals
                .as_ref()
                .map(|n| rotate_vectors(&r.transform, n)),
            src.colors.clone(),
        )?;
        write_point_cloud(out, &aligned)?;
    }
    if a.json {
        let v = serde_json::json!({
            "src": a.src, "dst": a.dst, "completed": a.complete,
            "method": options.method,
            "transform": r.transform, "rmse": r.rmse, "inlier_fraction": r.inlier_fraction,
            "iterations": r.iterations, "converged": r.converged,
            "output": a.output, "seconds": seconds,
        });
        println!("{v}");
    } else {
        println!(
            "{} -> {}{}: {} ICP, {} iterations ({}), RMSE {:.6}, inliers {:.1} %, {:.0} ms",
            a.src.display(),
            a.dst.display(),
            if a.complete { " (completions)" } else { "" },
            options.method,
            r.iterations,
            if r.converged {
                "converged"
            } else {
                "iteration cap"
            },
            r.rmse,
            100.0 * r.inlier_fraction,
            seconds * 1e3
        );
        println!("transform (src -> dst):");
        for row in &r.transform {
            println!(
                "  {:>10.6} {:>10.6} {:>10.6} {:>10.6}",
                row[0], row[1], row[2], row[3]
            );
        }
        if let Some(out) = &a.output {
            println!("aligned source -> {}", out.display());
        }
    }
    Ok(())
}

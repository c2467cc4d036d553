//! Commands that make data: `make-dataset`, `scan`, `depth-to-cloud`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use gascn_core::camera::{
    self, Intrinsics, MeshUnits, NoisePreset, ScanConfig, SensorModel, Viewpoints,
};
use gascn_core::data::make::{self, MakeConfig, Source, SplitFractions};
use gascn_core::data::UpAxis;
use gascn_core::io::{self, Format};
use gascn_core::mesh::{read_mesh, sample_surface};
use gascn_core::shapes::Category;
use gascn_core::PointCloud;

use super::{DepthToCloudArgs, MakeDatasetArgs, SampleArgs, ScanArgs};

/// `fx,fy,cx,cy` for a `width`×`height` image.
fn parse_intrinsics(text: &str, width: u32, height: u32) -> Result<Intrinsics> {
    let v: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("--intrinsics {text:?}: expected four numbers fx,fy,cx,cy"))?;
    let [fx, fy, cx, cy] = v[..] else {
        bail!(
            "--intrinsics {text:?}: expected four numbers fx,fy,cx,cy, got {}",
            v.len()
        );
    };
    Ok(Intrinsics::new(width, height, fx, fy, cx, cy)?)
}

/// `WIDTHxHEIGHT`.
fn parse_resolution(text: &str) -> Result<(u32, u32)> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    parsed.with_context(|| format!("--resolution {text:?}: expected WIDTHxHEIGHT, e.g. 160x120"))
}

/// The camera a `--resolution`/`--focal` pair describes (principal point at the centre).
fn camera_of(resolution: &str, focal: Option<f64>) -> Result<Intrinsics> {
    let (w, h) = parse_resolution(resolution)?;
    // PCN's 100 px at 160 px wide, scaled with the width by default.
    let f = focal.unwrap_or(100.0 * f64::from(w) / 160.0);
    Ok(Intrinsics::new(
        w,
        h,
        f,
        f,
        f64::from(w) / 2.0,
        f64::from(h) / 2.0,
    )?)
}

/// `--elevation MIN,MAX` about `up` → a band of upright cameras; none → the whole sphere.
fn viewpoints(elevation: Option<&str>, up: UpAxis) -> Result<Viewpoints> {
    let Some(text) = elevation else {
        return Ok(Viewpoints::Sphere);
    };
    let v: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("--elevation {text:?}: expected MIN,MAX in degrees"))?;
    let [min_deg, max_deg] = v[..] else {
        bail!("--elevation {text:?}: expected two numbers MIN,MAX in degrees");
    };
    let mut axis = [0.0; 3];
    axis[up.index()] = 1.0;
    let band = Viewpoints::Elevation {
        up: axis,
        min_deg,
        max_deg,
    };
    band.validate()?;
    Ok(band)
}

/// `--units`: stated, or unstated (metres assumed, checked by the core).
fn mesh_units(text: Option<&str>) -> Result<MeshUnits> {
    Ok(match text {
        Some(t) => MeshUnits::parse(t)?,
        None => MeshUnits::Unstated,
    })
}

fn parse_split(text: &str) -> Result<SplitFractions> {
    let v: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("--split {text:?}: expected train,val,test fractions"))?;
    let [train, val, test] = v[..] else {
        bail!("--split {text:?}: expected three fractions train,val,test");
    };
    let sum = train + val + test;
    if sum.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
        || v.iter().any(|x| !(x.is_finite() && *x >= 0.0))
    {
        bail!("--split {text:?}: fractions must be non-negative with a positive sum");
    }
    Ok(SplitFractions {
        val: val / sum,
        test: test / sum,
    })
}

pub(super) fn make_dataset(a: &MakeDatasetArgs) -> Result<bool> {
    let source = match (&a.meshes, a.procedural) {
        (Some(dir), false) => Source::Meshes { dir: dir.clone() },
        (None, true) => {
            let categories = match &a.categories {
                Some(list) => list
                    .split(',')
                    .map(|c| c.parse::<Category>())
                    .collect::<std::result::Result<Vec<_>, _>>()?,
                None => Category::ALL.to_vec(),
            };
            Source::Procedural {
                categories,
                per_category: a.per_category,
            }
        }
        _ => bail!("give exactly one of --procedural or --meshes DIR"),
    };
    let up = match &a.up {
        Some(u) => UpAxis::parse(u)?,
        None => UpAxis::Z,
    };
    let config = MakeConfig {
        source,
        complete_points: a.points,
        views: a.views,
        intrinsics: camera_of(&a.resolution, a.focal)?,
        noise: NoisePreset::parse(&a.noise)?,
        seed: a.seed,
        fractions: parse_split(&a.split)?,
        min_view_points: a.min_view_points,
        up,
        viewpoints: viewpoints(a.elevation.as_deref(), up)?,
        protocol: a.protocol.parse()?,
        units: mesh_units(a.units.as_deref())?,
    };
    let bar = super::progress_bar(0, "objects", "", false)?;
    bar.enable_steady_tick(Duration::from_millis(500));
    let summary = make::make_dataset(&config, &a.out, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("dataset      {}", a.out.display());
        println!(
            "written      {} objects (train {}, val {}, test {}), {} kept from an earlier run",
            summary.written.iter().sum::<usize>(),
            summary.written[0],
            summary.written[1],
            summary.written[2],
            summary.skipped
        );
        let (lo, mean, hi) = summary.partial_points;
        println!(
            "views        {} per object; partial points min {lo}, mean {mean:.0}, max {hi}; {} redrawn",
            a.views, summary.redrawn_views
        );
        println!("complete     {} points per object", a.points);
        println!(
            "{:<14} {:>6} {:>6} {:>6}",
            "category", "train", "val", "test"
        );
        for (cat, [tr, va, te]) in &summary.categories {
            println!("{cat:<14} {tr:>6} {va:>6} {te:>6}");
        }
        println!("time         {:.1} s", summary.seconds);
    }
    for (object, reason) in &summary.failed {
        eprintln!("failed: {object}: {reason}");
    }
    if !summary.failed.is_empty() {
        eprintln!(
            "{} object(s) failed; the rest were written",
            summary.failed.len()
        );
    }
    Ok(summary.failed.is_empty())
}

/// `scan.ply` → `scan_00.ply`, `scan_01.ply`, … for several views.
fn view_path(out: &Path, i: usize, views: usize) -> PathBuf {
    if views == 1 {
        return out.to_owned();
    }
    let stem = out
        .file_stem()
        .map_or_else(|| "view".to_owned(), |s| s.to_string_lossy().into_owned());
    let name = match out.extension() {
        Some(ext) => format!("{stem}_{i:02}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{i:02}"),
    };
    out.with_file_name(name)
}

pub(super) fn sample(a: &SampleArgs) -> Result<()> {
    let format = Format::from_path(&a.output)?;
    let mesh = read_mesh(&a.mesh)?;
    let cloud = sample_surface(&mesh, a.points, a.seed)?;
    io::write_point_cloud_as(&a.output, &cloud, format)?;
    eprintln!(
        "wrote {} points sampled on {} triangles ({:.4} square units) to {}",
        cloud.len(),
        mesh.len(),
        mesh.area(),
        a.output.display()
    );
    Ok(())
}

pub(super) fn scan(a: &ScanArgs) -> Result<()> {
    let format = Format::from_path(&a.output)?;
    let mesh = read_mesh(&a.mesh)?;
    let config = ScanConfig {
        views: a.views,
        intrinsics: camera_of(&a.resolution, a.focal)?,
        distance: a.distance,
        sensor: SensorModel::preset(NoisePreset::parse(&a.noise)?),
        viewpoints: viewpoints(a.elevation.as_deref(), UpAxis::parse(&a.up)?)?,
        seed: a.seed,
        units: mesh_units(a.units.as_deref())?,
    };
    let views = camera::scan_in_place(&mesh, &config)
        .with_context(|| format!("scanning {}", a.mesh.display()))?;
    if a.merge {
        let points: Vec<_> = views.iter().flat_map(|v| v.cloud.points.clone()).collect();
        let n = points.len();
        io::write_point_cloud_as(&a.output, &PointCloud::from_points(points), format)?;
        eprintln!(
            "wrote {n} points from {} views to {}",
            views.len(),
            a.output.display()
        );
        return Ok(());
    }
    for (i, v) in views.iter().enumerate() {
        let path = view_path(&a.output, i, views.len());
        if v.cloud.is_empty() {
            eprintln!("view {i:02}: no returns (the object is outside the view), not written");
            continue;
        }
        io::write_point_cloud_as(&path, &v.cloud, format)?;
        let eye = v.pose.eye();
        eprintln!(
            "view {i:02}: {:>6} points -> {} (camera at {:.6} {:.6} {:.6})",
            v.cloud.len(),
            path.display(),
            eye[0],
            eye[1],
            eye[2]
        );
    }
    Ok(())
}

pub(super) fn depth_to_cloud(a: &DepthToCloudArgs) -> Result<()> {
    let format = Format::from_path(&a.output)?;
    let png = camera::read_depth_png(&a.depth)?;
    let intrinsics = parse_intrinsics(&a.intrinsics, png.width, png.height)?;
    let cloud =
        camera::depth_png_to_cloud(&a.depth, &intrinsics, a.depth_scale, a.mask.as_deref())?;
    if cloud.is_empty() {
        bail!(
            "{}: no valid depth pixels{}",
            a.depth.display(),
            if a.mask.is_some() {
                " inside the mask"
            } else {
                ""
            }
        );
    }
    io::write_point_cloud_as(&a.output, &cloud, format)?;
    eprintln!(
        "wrote {} points ({}x{} depth image) to {}",
        cloud.len(),
        png.width,
        png.height,
        a.output.display()
    );
    Ok(())
}

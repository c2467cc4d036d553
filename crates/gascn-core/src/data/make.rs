//! Making a PCN-style dataset from meshes: procedural shapes or a folder of mesh files.
//!
//! For every object: a complete cloud of `complete_points` samples, uniform over the surface
//! ([`sample_surface`]), and `views` partial clouds from the virtual depth camera
//! ([`camera::scan`]) with a sensor model, in the object's own frame and units (the sensor model
//! sees the mesh in metres, see [`MeshUnits`]), written in the PCN layout
//! by [`DatasetWriter`]. Objects are assigned to train/val/test per category by a seeded
//! shuffle, so no object's views are split across sets. Every random choice derives from
//! `MakeConfig::seed` and the object's name, so the same command makes the same files, and a
//! rerun into the same folder skips the objects already written.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::camera::{
    self, Intrinsics, MeshUnits, NoisePreset, ScanConfig, SensorModel, View, Viewpoints,
};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::mesh::{read_mesh, sample_surface, MeshFormat, TriMesh, DEFAULT_SAMPLES};
use crate::shapes::{self, Category};

use super::frame::UpAxis;
use super::layout::{DatasetMeta, DatasetWriter, Split, ViewRecord, ViewsFile};
use crate::seed::mix;

/// Where the objects come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// gascn's procedural families ([`crate::shapes`]), `per_category` objects of each.
    Procedural {
        /// The categories to make.
        categories: Vec<Category>,
        /// Objects per category.
        per_category: usize,
    },
    /// Every mesh file (OBJ, PLY, OFF, STL) under a folder, recursively; an object's
    /// category is the name of the folder holding it (the root's own name for files directly
    /// in it), its model name the file stem.
    Meshes {
        /// The folder.
        dir: PathBuf,
    },
}

/// Fractions of each category's objects that go to validation and test (the rest train).
/// `val + test` may reach 1: a folder made into a validation or test set alone
/// (`val: 1.0`), as a recipe does for objects it assigns to a split by name.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SplitFractions {
    /// Validation fraction in `[0, 1]`.
    pub val: f64,
    /// Test fraction in `[0, 1]`; `val + test ≤ 1`.
    pub test: f64,
}

impl Default for SplitFractions {
    /// 80 / 10 / 10.
    fn default() -> Self {
        SplitFractions {
            val: 0.1,
            test: 0.1,
        }
    }
}

/// How each partial view's camera is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Protocol {
    /// Every view with [`MakeConfig`]'s intrinsics, sensor and viewpoints, the camera at the
    /// distance where the object fits the image (PCN's protocol).
    #[default]
    Fixed,
    /// Every view draws its own camera and sensor, so a model trained on it has seen the
    /// spread of real set-ups rather than one virtual camera: distance 0.6–4 × the object's
    /// diagonal (log-uniform) with the focal length fitted so the object fills 60–100 % of
    /// the frame; 160 × 120, 320 × 240 or 640 × 480 images; half the views anywhere on the
    /// sphere, half in an upright elevation band (a robot or tripod looking down); sensor
    /// off, light or realistic; 30 % of views with the bottom cut by a table plane (up to 8 %
    /// of the height); 30 % thinned to 5–50 % of their returns (sparse sensors). What each
    /// view drew is recorded in `views.json` ([`ViewProtocol`]).
    Mixed,
}

impl std::str::FromStr for Protocol {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "fixed" | "pcn" => Ok(Protocol::Fixed),
            "mixed" => Ok(Protocol::Mixed),
            _ => Err(Error::invalid(
                "protocol",
                format!("{s:?}: expected fixed (PCN's camera) or mixed"),
            )),
        }
    }
}

/// Everything [`make_dataset`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct MakeConfig {
    /// The objects.
    pub source: Source,
    /// Points per complete cloud (PCN: 16,384; the paper's bottle set: 9,216).
    pub complete_points: usize,
    /// Partial views per object (PCN: 8).
    pub views: usize,
    /// The virtual camera.
    pub intrinsics: Intrinsics,
    /// The sensor preset (recorded by name in `dataset.json`).
    pub noise: NoisePreset,
    /// Seed of every random choice.
    pub seed: u64,
    /// Split fractions.
    pub fractions: SplitFractions,
    /// A view with fewer returns is redrawn from another random pose (up to
    /// [`MAX_REDRAWS`] times); the model's graph needs at least k + 1 = 21 points.
    pub min_view_points: usize,
    /// The meshes' up axis (procedural shapes are z-up).
    pub up: UpAxis,
    /// Where the cameras stand (PCN: anywhere on the sphere); [`Protocol::Fixed`] only.
    pub viewpoints: Viewpoints,
    /// Fixed (PCN's) or per-view randomised cameras and sensors.
    pub protocol: Protocol,
    /// The meshes' length unit, for the sensor model ([`MeshUnits`]; procedural shapes are
    /// always metres). Every cloud of the dataset, complete and partial, is in the meshes' own
    /// units; `dataset.json` records the unit.
    pub units: MeshUnits,
}

impl Default for MakeConfig {
    fn default() -> Self {
        MakeConfig {
            source: Source::Procedural {
                categories: Category::ALL.to_vec(),
                per_category: 100,
            },
            complete_points: DEFAULT_SAMPLES,
            views: 8,
            intrinsics: Intrinsics::default(),
            noise: NoisePreset::Realistic,
            seed: 0,
            fractions: SplitFractions::default(),
            min_view_points: 64,
            up: UpAxis::Z,
            viewpoints: Viewpoints::Sphere,
            protocol: Protocol::Fixed,
            units: MeshUnits::Unstated,
        }
    }
}

impl MakeConfig {
    /// The unit the scans use: [`MakeConfig::units`] for mesh files, metres for procedural
    /// shapes (which are made in metres).
    #[must_use]
    pub fn units_of_source(&self) -> MeshUnits {
        match self.source {
            Source::Procedural { .. } => MeshUnits::METRES,
            Source::Meshes { .. } => self.units,
        }
    }
}

/// How many times a too-sparse view is redrawn before the object is reported as failed.
pub const MAX_REDRAWS: usize = 8;

/// One object to make.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Its split.
    pub split: Split,
    /// Category folder name.
    pub category: String,
    /// Model name.
    pub model: String,
    /// Where its mesh comes from.
    pub origin: Origin,
}

/// Where a [`Job`]'s mesh comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Origin {
    /// `shapes::generate(category, seed)`.
    Procedural(Category, u64),
    /// A mesh file.
    File(PathBuf),
}

/// What [`make_dataset`] did.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct MakeSummary {
    /// The dataset folder.
    pub out: PathBuf,
    /// Objects written in this run, per split `[train, val, test]`.
    pub written: [usize; 3],
    /// Objects found complete from an earlier run and kept.
    pub skipped: usize,
    /// Objects that failed, with the reason (a bad mesh file, a view that stayed empty).
    pub failed: Vec<(String, String)>,
    /// `(category, [train, val, test])` object counts in the final index.
    pub categories: Vec<(String, [usize; 3])>,
    /// Views redrawn for having too few points.
    pub redrawn_views: usize,
    /// Smallest, mean and largest partial size written in this run (points).
    pub partial_points: (usize, f64, usize),
    /// Wall time, seconds.
    pub seconds: f64,
}

fn fnv(s: &str) -> u64 {
    crate::seed::fnv1a(s.as_bytes())
}

/// Splits one category's sorted model list by a seeded shuffle. Every split of a category
/// with at least three objects gets at least one when its fraction is positive.
fn assign_splits(
    models: &mut [String],
    category: &str,
    seed: u64,
    f: SplitFractions,
) -> Vec<Split> {
    models.sort();
    let n = models.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, fnv(category), 7));
    for i in (1..n).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let count = |frac: f64| -> usize {
        let c = (frac * n as f64).round() as usize;
        if frac > 0.0 && n >= 3 {
            c.max(1)
        } else {
            c
        }
    };
    let n_test = count(f.test).min(n);
    let n_val = count(f.val).min(n - n_test);
    let mut splits = vec![Split::Train; n];
    for (rank, &i) in order.iter().enumerate() {
        splits[i] = if rank < n_test {
            Split::Test
        } else if rank < n_test + n_val {
            Split::Val
        } else {
            Split::Train
        };
    }
    splits
}

/// The objects a config makes, in a fixed order (category, then model).
///
/// # Errors
/// [`Error::Io`] when the mesh folder cannot be listed; [`Error::InvalidArgument`] when there
/// is nothing to make or the fractions are out of range.
pub fn plan(config: &MakeConfig) -> Result<Vec<Job>> {
    let f = config.fractions;
    if !(0.0..=1.0).contains(&f.val) || !(0.0..=1.0).contains(&f.test) || f.val + f.test > 1.0 {
        return Err(Error::invalid(
            "fractions",
            format!(
                "val {} and test {} must each be in [0, 1], their sum at most 1",
                f.val, f.test
            ),
        ));
    }
    let mut jobs = Vec::new();
    match &config.source {
        Source::Procedural {
            categories,
            per_category,
        } => {
            if categories.is_empty() || *per_category == 0 {
                return Err(Error::invalid(
                    "per_category",
                    "at least one category and one object per category",
                ));
            }
            for &cat in categories {
                let mut models: Vec<String> = (0..*per_category)
                    .map(|i| format!("{}-{i:05}", cat.name()))
                    .collect();
                let splits = assign_splits(&mut models, cat.name(), config.seed, f);
                for (i, (model, split)) in models.into_iter().zip(splits).enumerate() {
                    let seed = mix(config.seed, fnv(cat.name()), i as u64);
                    jobs.push(Job {
                        split,
                        category: cat.name().to_owned(),
                        model,
                        origin: Origin::Procedural(cat, seed),
                    });
                }
            }
        }
        Source::Meshes { dir } => {
            let mut files = Vec::new();
            collect_meshes(dir, &mut files)?;
            if files.is_empty() {
                return Err(Error::invalid(
                    "meshes",
                    format!(
                        "no mesh files (.obj, .ply, .off, .stl) under {}",
                        dir.display()
                    ),
                ));
            }
            let root_name = dir
                .canonicalize()
                .ok()
                .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
                .unwrap_or_else(|| "meshes".to_owned());
            let mut by_cat: std::collections::BTreeMap<String, Vec<(String, PathBuf)>> =
                std::collections::BTreeMap::new();
            for path in files {
                let cat = match path.parent() {
                    Some(p) if p != dir.as_path() => p
                        .file_name()
                        .map_or_else(|| root_name.clone(), |n| n.to_string_lossy().into_owned()),
                    _ => root_name.clone(),
                };
                let stem = path
                    .file_stem()
                    .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
                by_cat.entry(cat).or_default().push((stem, path));
            }
            for (cat, mut entries) in by_cat {
                entries.sort();
                // Two files with one stem (bunny.obj, bunny.ply) keep distinct model names.
                let mut names: Vec<String> = Vec::new();
                for (stem, path) in &entries {
                    let mut name = stem.replace(['/', '\\'], "_");
                    if names.contains(&name) {
                        let ext = path
                            .extension()
                            .map_or_else(String::new, |e| e.to_string_lossy().into_owned());
                        name = format!("{name}-{ext}");
                    }
                    names.push(name);
                }
                let mut sorted = names.clone();
                let splits = assign_splits(&mut sorted, &cat, config.seed, f);
                for (name, (_, path)) in names.into_iter().zip(entries) {
                    let pos = sorted.iter().position(|m| *m == name).unwrap_or(0);
                    jobs.push(Job {
                        split: splits[pos],
                        category: cat.clone(),
                        model: name,
                        origin: Origin::File(path),
                    });
                }
            }
        }
    }
    Ok(jobs)
}

fn collect_meshes(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut paths = Vec::new();
    for e in entries {
        paths.push(e.map_err(|e| Error::io(dir, e))?.path());
    }
    paths.sort();
    for p in paths {
        if p.is_dir() {
            collect_meshes(&p, out)?;
        } else if MeshFormat::from_path(&p).is_ok() {
            out.push(p);
        }
    }
    Ok(())
}

/// The mesh of a job.
fn load(job: &Job) -> Result<TriMesh> {
    match &job.origin {
        Origin::Procedural(cat, seed) => Ok(shapes::generate(*cat, *seed)),
        Origin::File(path) => read_mesh(path),
    }
}

/// Scans a mesh in its own frame ([`camera::scan_in_place`]), redrawing views with fewer than
/// `min_view_points` returns from other random poses.
fn scan_object(
    mesh: &TriMesh,
    config: &MakeConfig,
    seed: u64,
    redrawn: &AtomicUsize,
) -> Result<Vec<(View, Option<ViewProtocol>)>> {
    if config.protocol == Protocol::Mixed {
        return (0..config.views)
            .map(|i| {
                let mut attempt = 0;
                loop {
                    let (view, drawn) = mixed_view(mesh, config, mix(seed, i as u64, attempt))?;
                    if view.cloud.len() >= config.min_view_points {
                        return Ok((view, Some(drawn)));
                    }
                    if attempt as usize == MAX_REDRAWS {
                        return Err(too_sparse(i, view.cloud.len(), config));
                    }
                    attempt += 1;
                    redrawn.fetch_add(1, Ordering::Relaxed);
                }
            })
            .collect();
    }
    let scan_config = ScanConfig {
        views: config.views,
        intrinsics: config.intrinsics,
        distance: None,
        sensor: SensorModel::preset(config.noise),
        viewpoints: config.viewpoints,
        seed,
        units: config.units_of_source(),
    };
    let mut views = camera::scan_in_place(mesh, &scan_config)?;
    for (i, view) in views.iter_mut().enumerate() {
        let mut attempt = 0;
        while view.cloud.len() < config.min_view_points {
            if attempt == MAX_REDRAWS {
                return Err(too_sparse(i, view.cloud.len(), config));
            }
            attempt += 1;
            redrawn.fetch_add(1, Ordering::Relaxed);
            let again = ScanConfig {
                views: 1,
                seed: mix(seed, i as u64, attempt as u64),
                ..scan_config
            };
            if let Some(v) = camera::scan_in_place(mesh, &again)?.pop() {
                *view = v;
            }
        }
    }
    Ok(views.into_iter().map(|v| (v, None)).collect())
}

fn too_sparse(view: usize, points: usize, config: &MakeConfig) -> Error {
    Error::invalid(
        "views",
        format!(
            "view {view} still has {points} points (< {}) after {MAX_REDRAWS} redraws",
            config.min_view_points
        ),
    )
}

/// What one [`Protocol::Mixed`] view drew, recorded in `views.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewProtocol {
    /// Pinhole intrinsics `[fx, fy, cx, cy]`, pixels.
    pub intrinsics: [f64; 4],
    /// Image `[width, height]`, pixels.
    pub resolution: [u32; 2],
    /// Camera distance from the bounding-box centre ÷ the bounding-box diagonal.
    pub distance_over_diagonal: f64,
    /// Sensor preset name (`off`, `light`, `realistic`).
    pub noise: String,
    /// Upright camera in an elevation band `[min, max]` degrees, or `None` = anywhere on the
    /// sphere with a random roll.
    pub elevation_deg: Option<[f64; 2]>,
    /// Returns below this fraction of the object's height were cut (a table plane), 0 = none.
    pub table_cut: f64,
    /// Fraction of the returns kept (1 = all).
    pub keep: f64,
}

/// One view of [`Protocol::Mixed`]: draws the camera and sensor from `seed`, scans, then
/// applies the table cut and the thinning. Deterministic for a seed.
fn mixed_view(mesh: &TriMesh, config: &MakeConfig, seed: u64) -> Result<(View, ViewProtocol)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let Some((lo, hi)) = mesh.bounds() else {
        return Err(Error::invalid("mesh", "the mesh has no vertices"));
    };
    let centre = [0, 1, 2].map(|d| 0.5 * (f64::from(lo[d]) + f64::from(hi[d])));
    let diagonal = (0..3)
        .map(|d| (f64::from(hi[d]) - f64::from(lo[d])).powi(2))
        .sum::<f64>()
        .sqrt();
    // The sphere the camera must see, about the box centre (what scan_in_place orbits).
    let radius = mesh
        .vertices
        .iter()
        .map(|v| {
            (0..3)
                .map(|d| (f64::from(v[d]) - centre[d]).powi(2))
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
        .sqrt()
        .max(1e-9);
    let (width, height) = match rng.random_range(0..20) {
        0..=7 => (160, 120),
        8..=14 => (320, 240),
        _ => (640, 480),
    };
    let ratio = (0.6f64.ln() + rng.random::<f64>() * (4.0f64.ln() - 0.6f64.ln())).exp();
    let distance = (ratio * diagonal).max(1.05 * radius);
    // Fill: the bounding sphere spans 60–100 % of the narrower half field of view. The
    // half-angle it subtends is asin(r / d); the focal length follows from tan of the FOV.
    let fill = rng.random_range(0.6..1.0);
    let half_fov = ((radius / distance).min(1.0).asin() / fill).min(1.4);
    let f = (f64::from(height) / 2.0) / half_fov.tan();
    let intrinsics = Intrinsics::centered(width, height, f)?;
    let noise = match rng.random_range(0..4) {
        0 => NoisePreset::Off,
        1 => NoisePreset::Light,
        _ => NoisePreset::Realistic,
    };
    let mut up = [0.0; 3];
    up[config.up.index()] = 1.0;
    let (viewpoints, elevation_deg) = if rng.random::<bool>() {
        (Viewpoints::Sphere, None)
    } else {
        let min_deg: f64 = rng.random_range(-10.0..40.0);
        let max_deg = (min_deg + rng.random_range(15.0..50.0)).min(89.0);
        (
            Viewpoints::Elevation {
                up,
                min_deg,
                max_deg,
            },
            Some([min_deg, max_deg]),
        )
    };
    let scan_config = ScanConfig {
        views: 1,
        intrinsics,
        distance: Some(distance),
        sensor: SensorModel::preset(noise),
        viewpoints,
        seed: rng.random(),
        units: config.units_of_source(),
    };
    let mut view = camera::scan_in_place(mesh, &scan_config)?
        .pop()
        .ok_or_else(|| Error::invalid("views", "the scan returned no view"))?;
    let axis = config.up.index();
    let table_cut = if rng.random_range(0..10) < 3 {
        rng.random_range(0.0..0.08)
    } else {
        0.0
    };
    if table_cut > 0.0 {
        let floor = f64::from(lo[axis]) + table_cut * f64::from(hi[axis] - lo[axis]);
        view.cloud.points.retain(|p| f64::from(p[axis]) >= floor);
    }
    let keep = if rng.random_range(0..10) < 3 {
        rng.random_range(0.05..0.5)
    } else {
        1.0
    };
    if keep < 1.0 {
        view.cloud.points.retain(|_| rng.random::<f64>() < keep);
    }
    let drawn = ViewProtocol {
        intrinsics: [intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy],
        resolution: [width, height],
        distance_over_diagonal: distance / diagonal.max(1e-12),
        noise: noise.name().to_owned(),
        elevation_deg,
        table_cut,
        keep,
    };
    Ok((view, drawn))
}

/// One object end to end, in the mesh's own frame; returns the partial sizes.
fn make_object(
    writer: &DatasetWriter,
    job: &Job,
    config: &MakeConfig,
    redrawn: &AtomicUsize,
) -> Result<Vec<usize>> {
    let mesh = load(job)?;
    let key = fnv(&format!("{}/{}", job.category, job.model));
    let complete = sample_surface(&mesh, config.complete_points, mix(config.seed, key, 1))?;
    let views = scan_object(&mesh, config, mix(config.seed, key, 2), redrawn)?;
    let k = &config.intrinsics;
    let records = views
        .iter()
        .enumerate()
        .map(|(i, (v, drawn))| {
            let m = v.pose.camera_to_object.to_homogeneous();
            ViewRecord {
                file: super::layout::view_file(i),
                camera_to_object: std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)])),
                points: v.cloud.len(),
                protocol: drawn.as_ref().and_then(|d| serde_json::to_value(d).ok()),
            }
        })
        .collect();
    let views_file = ViewsFile {
        // Mixed views each have their own camera (in their record).
        intrinsics: (config.protocol == Protocol::Fixed)
            .then_some(([k.fx, k.fy, k.cx, k.cy], [k.width, k.height])),
        views: records,
    };
    let partials: Vec<PointCloud> = views.into_iter().map(|(v, _)| v.cloud).collect();
    writer.write_object_files(
        job.split,
        &job.category,
        &job.model,
        &complete,
        &partials,
        Some(&views_file),
    )?;
    Ok(partials.iter().map(PointCloud::len).collect())
}

/// Makes (or resumes) a dataset in `out`. `progress(done, total)` is called after each object.
/// Temporary files that a killed run left under `out` are removed first (see
/// [`crate::io::remove_stale_temps`]).
///
/// Objects are made in parallel (rayon). One object failing (an unreadable mesh file, a view
/// that stays empty) does not stop the others: it is listed in [`MakeSummary::failed`]. The
/// index files are written at the end, over every object present, including those of earlier
/// runs.
///
/// # Errors
/// Errors of [`plan`], and [`Error::Io`] when `out` or the index cannot be written.
pub fn make_dataset(
    config: &MakeConfig,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MakeSummary> {
    let start = Instant::now();
    if config.views == 0 || config.complete_points == 0 {
        return Err(Error::invalid(
            "views",
            "views and complete points must be at least 1",
        ));
    }
    config.units.validate()?;
    let jobs = plan(config)?;
    // A killed run of this job left the temporary file of each write it was in; the folder
    // is this job's (writes of a live process, a concurrent job's, are spared).
    crate::io::remove_stale_temps_under(out)?;
    let writer = DatasetWriter::create(out)?;
    let done = AtomicUsize::new(0);
    let redrawn = AtomicUsize::new(0);
    let outcomes: Vec<std::result::Result<Option<Vec<usize>>, String>> = jobs
        .par_iter()
        .map(|job| {
            let result = if writer.has_object(job.split, &job.category, &job.model) {
                Ok(None)
            } else {
                make_object(&writer, job, config, &redrawn)
                    .map(Some)
                    .map_err(|e| e.to_string())
            };
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, jobs.len());
            result
        })
        .collect();

    let writer = Mutex::new(writer);
    let mut summary = MakeSummary {
        out: out.to_owned(),
        ..MakeSummary::default()
    };
    let mut sizes = Vec::new();
    for (job, outcome) in jobs.iter().zip(outcomes) {
        match outcome {
            Ok(made) => {
                if let Ok(mut w) = writer.lock() {
                    w.record(job.split, &job.category, &job.model);
                }
                match made {
                    Some(s) => {
                        summary.written[split_slot(job.split)] += 1;
                        sizes.extend(s);
                    }
                    None => summary.skipped += 1,
                }
            }
            Err(reason) => summary
                .failed
                .push((format!("{}/{}", job.category, job.model), reason)),
        }
    }
    summary.redrawn_views = redrawn.into_inner();
    if !sizes.is_empty() {
        let mean = sizes.iter().sum::<usize>() as f64 / sizes.len() as f64;
        let lo = sizes.iter().copied().min().unwrap_or(0);
        let hi = sizes.iter().copied().max().unwrap_or(0);
        summary.partial_points = (lo, mean, hi);
    }
    let writer = writer
        .into_inner()
        .map_err(|_| Error::invalid("writer", "a worker thread panicked"))?;
    let meta = DatasetMeta {
        version: 1,
        up: config.up,
        complete_points: config.complete_points,
        views: config.views,
        source: match &config.source {
            Source::Procedural { .. } => "procedural".to_owned(),
            Source::Meshes { dir } => format!("meshes:{}", dir.display()),
        },
        seed: config.seed,
        extra: serde_json::json!({
            "noise": config.noise.to_string(),
            "intrinsics": {
                "width": config.intrinsics.width, "height": config.intrinsics.height,
                "fx": config.intrinsics.fx, "fy": config.intrinsics.fy,
                "cx": config.intrinsics.cx, "cy": config.intrinsics.cy,
            },
            "fractions": config.fractions,
            "min_view_points": config.min_view_points,
            "protocol": match config.protocol {
                Protocol::Fixed => "fixed",
                Protocol::Mixed => "mixed",
            },
            "viewpoints": match config.viewpoints {
                Viewpoints::Sphere => serde_json::json!("sphere"),
                Viewpoints::Elevation { up, min_deg, max_deg } => serde_json::json!({
                    "up": up, "min_elevation_deg": min_deg, "max_elevation_deg": max_deg,
                }),
            },
            // The clouds are in the meshes' own units; the sensor model saw them in metres.
            "units": config.units_of_source().name(),
            "metres_per_unit": config.units_of_source().metres_per_unit(),
            "generator": concat!("gascn ", env!("CARGO_PKG_VERSION")),
        }),
    };
    let index = writer.finish(&meta)?;
    summary.categories = index
        .iter()
        .map(|c| {
            (
                c.taxonomy_id.clone(),
                [c.train.len(), c.val.len(), c.test.len()],
            )
        })
        .collect();
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

fn split_slot(s: Split) -> usize {
    match s {
        Split::Train => 0,
        Split::Val => 1,
        Split::Test => 2,
    }
}

//! The paper's §6.3 study: is registering two completed clouds more accurate than registering
//! the two partial views they came from?
//!
//! For each object of a split with at least two partial views: view 0 is the source and view 1
//! the destination. Both are stored in the object's frame (gascn's datasets write partials in
//! the object frame, with the camera poses in `views.json`), so the true relative motion is the
//! identity; the source is then moved by a random rigid perturbation `P` — a turn about the up
//! axis of up to [`StudyOptions::max_yaw_deg`], a tilt of up to [`StudyOptions::max_tilt_deg`]
//! (gravity is known to a robot, so the tilt is small) and a shift of up to
//! [`StudyOptions::max_shift`] of the object's size. ICP must find `P⁻¹`, (a) between the two
//! partials and (b) between their completions. Errors are measured against `P⁻¹`: rotation
//! (degrees), translation and the mean squared displacement of the object's ground-truth points
//! under `T_est · P` (the paper's MSE), all in the dataset's units.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{icp, transform_error, transform_points, IcpOptions, Registration};
use crate::cloud::{bounds, Point3};
use crate::complete::Completer;
use crate::data::{Dataset, UpAxis};
use crate::error::{Error, Result};

/// Settings of [`run_study`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudyOptions {
    /// ICP settings, the same for both arms.
    pub icp: IcpOptions,
    /// Largest turn about the up axis, degrees (default 30).
    pub max_yaw_deg: f64,
    /// Largest tilt about a horizontal axis, degrees (default 5).
    pub max_tilt_deg: f64,
    /// Largest shift, as a fraction of the ground truth's bounding-box half-diagonal
    /// (default 0.2).
    pub max_shift: f64,
    /// Seed of the perturbations (default 0).
    pub seed: u64,
    /// Study at most this many objects; `None` = all.
    pub limit: Option<usize>,
}

impl Default for StudyOptions {
    fn default() -> Self {
        StudyOptions {
            icp: IcpOptions::default(),
            max_yaw_deg: 30.0,
            max_tilt_deg: 5.0,
            max_shift: 0.2,
            seed: 0,
            limit: None,
        }
    }
}

/// Errors of one registration against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ArmError {
    /// Rotation error, degrees.
    pub rotation_deg: f64,
    /// Translation error, dataset units.
    pub translation: f64,
    /// Mean squared displacement of the ground-truth points, dataset units².
    pub mse: f64,
}

/// One studied object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyObject {
    /// Category name.
    pub category: String,
    /// Model name.
    pub model: String,
    /// Partial → partial.
    pub partial: ArmError,
    /// Completion → completion.
    pub completed: ArmError,
}

/// Means over a set of objects.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StudyMeans {
    /// Partial → partial.
    pub partial: ArmError,
    /// Completion → completion.
    pub completed: ArmError,
    /// Objects averaged.
    pub objects: usize,
}

/// The study's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyResult {
    /// Every object.
    pub objects: Vec<StudyObject>,
    /// Means per category.
    pub categories: BTreeMap<String, StudyMeans>,
    /// Means over all objects.
    pub overall: StudyMeans,
    /// Objects skipped, with the reason (`category/model`, reason).
    pub skipped: Vec<(String, String)>,
}

/// The clouds of one studied object, for pictures.
#[derive(Debug)]
pub struct StudyExample<'a> {
    /// The object.
    pub object: &'a StudyObject,
    /// Perturbed source partial and destination partial.
    pub partials: (&'a [Point3], &'a [Point3]),
    /// Completions of both.
    pub completions: (&'a [Point3], &'a [Point3]),
    /// The two registrations (partial, completed).
    pub registrations: (&'a Registration, &'a Registration),
}

fn means(objs: &[&StudyObject]) -> StudyMeans {
    let k = objs.len().max(1) as f64;
    let avg = |f: &dyn Fn(&StudyObject) -> f64| objs.iter().map(|o| f(o)).sum::<f64>() / k;
    StudyMeans {
        partial: ArmError {
            rotation_deg: avg(&|o| o.partial.rotation_deg),
            translation: avg(&|o| o.partial.translation),
            mse: avg(&|o| o.partial.mse),
        },
        completed: ArmError {
            rotation_deg: avg(&|o| o.completed.rotation_deg),
            translation: avg(&|o| o.completed.translation),
            mse: avg(&|o| o.completed.mse),
        },
        objects: objs.len(),
    }
}

/// A random perturbation as described in the module docs, about the cloud's centre.
fn perturbation(
    rng: &mut ChaCha8Rng,
    o: &StudyOptions,
    up: UpAxis,
    size: f64,
    centre: Vector3<f64>,
) -> [[f64; 4]; 4] {
    let up_v = match up {
        UpAxis::Y => Vector3::y(),
        UpAxis::Z => Vector3::z(),
    };
    let yaw = rng
        .random_range(-o.max_yaw_deg..=o.max_yaw_deg)
        .to_radians();
    let az = rng.random_range(0.0..std::f64::consts::TAU);
    let horizontal = match up {
        UpAxis::Z => Vector3::new(az.cos(), az.sin(), 0.0),
        UpAxis::Y => Vector3::new(az.cos(), 0.0, az.sin()),
    };
    let tilt = rng
        .random_range(-o.max_tilt_deg..=o.max_tilt_deg)
        .to_radians();
    let r = Rotation3::from_axis_angle(&Unit::new_normalize(horizontal), tilt)
        * Rotation3::from_axis_angle(&Unit::new_normalize(up_v), yaw);
    let dir = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let shift = if dir.norm() > 1e-9 {
        dir.normalize()
    } else {
        Vector3::x()
    } * rng.random_range(0.0..=o.max_shift)
        * size;
    let rm: Matrix3<f64> = *r.matrix();
    // Turn about the centre, then shift: p ↦ R (p − c) + c + s.
    let t = centre - rm * centre + shift;
    let mut m = [[0.0; 4]; 4];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = rm[(i, j)];
        }
        m[i][3] = t[i];
    }
    m[3][3] = 1.0;
    m
}

fn compose(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            out[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn invert_rigid(m: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = m[j][i];
        }
        out[i][3] = -(0..3).map(|k| m[k][i] * m[k][3]).sum::<f64>();
    }
    out[3][3] = 1.0;
    out
}

fn arm_error(estimate: &[[f64; 4]; 4], perturb: &[[f64; 4]; 4], truth: &[Point3]) -> ArmError {
    let (rotation_deg, translation) = transform_error(estimate, &invert_rigid(perturb));
    let moved = transform_points(&compose(estimate, perturb), truth);
    let mse = moved
        .iter()
        .zip(truth)
        .map(|(a, b)| (0..3).map(|d| f64::from(a[d] - b[d]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / truth.len().max(1) as f64;
    ArmError {
        rotation_deg,
        translation,
        mse,
    }
}

/// Runs the study on `dataset` with `completer`, calling `on_object` for each studied object.
///
/// # Errors
/// [`Error::InvalidArgument`] when no object has two usable views; errors of `on_object`.
/// Per-object failures (a view that cannot be read, completed or registered) are listed in
/// [`StudyResult::skipped`].
pub fn run_study(
    dataset: &Dataset,
    completer: &Completer,
    options: &StudyOptions,
    mut on_object: impl FnMut(&StudyExample<'_>) -> Result<()>,
) -> Result<StudyResult> {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = options
        .limit
        .map_or(dataset.len(), |l| l.min(dataset.len()));
    let mut objects = Vec::new();
    let mut skipped = Vec::new();
    for i in 0..n {
        let name = format!("{}/{}", dataset.category_of(i), dataset.objects()[i].model);
        if dataset.objects()[i].views < 2 {
            skipped.push((name, "fewer than two partial views".to_string()));
            continue;
        }
        // Draw the perturbation first so object i's does not depend on earlier skips.
        let draw = rng.random::<u64>();
        let attempt = || -> Result<(StudyObject, [Vec<Point3>; 4], [Registration; 2])> {
            let a = dataset.load(i, 0)?;
            let b = dataset.load(i, 1)?;
            let truth = &a.complete.points;
            let (lo, hi) = bounds(truth).ok_or_else(|| Error::invalid("complete", "empty"))?;
            let size = 0.5
                * (0..3)
                    .map(|d| f64::from(hi[d] - lo[d]).powi(2))
                    .sum::<f64>()
                    .sqrt();
            let centre = Vector3::from_fn(|d, _| 0.5 * f64::from(lo[d] + hi[d]));
            let mut local = ChaCha8Rng::seed_from_u64(draw);
            let p = perturbation(&mut local, options, dataset.up(), size, centre);
            let src = transform_points(&p, &a.partial.points);
            let dst = b.partial.points.clone();
            let r_partial = icp(&src, &dst, None, &options.icp)?;
            let cs = completer.complete(&src)?;
            let cd = completer.complete(&dst)?;
            let r_completed = icp(&cs.fine, &cd.fine, cd.normals.as_deref(), &options.icp)?;
            let obj = StudyObject {
                category: a.category.clone(),
                model: a.model.clone(),
                partial: arm_error(&r_partial.transform, &p, truth),
                completed: arm_error(&r_completed.transform, &p, truth),
            };
            Ok((obj, [src, dst, cs.fine, cd.fine], [r_partial, r_completed]))
        };
        match attempt() {
            Ok((obj, clouds, regs)) => {
                on_object(&StudyExample {
                    object: &obj,
                    partials: (&clouds[0], &clouds[1]),
                    completions: (&clouds[2], &clouds[3]),
                    registrations: (&regs[0], &regs[1]),
                })?;
                objects.push(obj);
            }
            Err(e) => skipped.push((name, e.to_string())),
        }
    }
    if objects.is_empty() {
        return Err(Error::invalid(
            "dataset",
            format!(
                "{}: no object of the {} split could be studied{}",
                dataset.root().display(),
                dataset.split(),
                skipped
                    .first()
                    .map(|(o, r)| format!(" (first: {o}: {r})"))
                    .unwrap_or_default()
            ),
        ));
    }
    let mut by_cat: BTreeMap<String, Vec<&StudyObject>> = BTreeMap::new();
    for o in &objects {
        by_cat.entry(o.category.clone()).or_default().push(o);
    }
    let categories = by_cat.iter().map(|(c, v)| (c.clone(), means(v))).collect();
    let overall = means(&objects.iter().collect::<Vec<_>>());
    Ok(StudyResult {
        objects,
        categories,
        overall,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perturbations_invert_and_errors_vanish_for_the_exact_answer() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let o = StudyOptions::default();
        let p = perturbation(&mut rng, &o, UpAxis::Z, 0.1, Vector3::new(0.1, 0.2, 0.3));
        let truth: Vec<Point3> = (0..50).map(|i| [i as f32 * 0.01, 0.1, 0.2]).collect();
        let e = arm_error(&invert_rigid(&p), &p, &truth);
        assert!(
            e.rotation_deg < 1e-6 && e.translation < 1e-9 && e.mse < 1e-12,
            "{e:?}"
        );
        let id = compose(&p, &invert_rigid(&p));
        for (i, row) in id.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - f64::from(u8::from(i == j))).abs() < 1e-12);
            }
        }
        // The identity as an estimate leaves the whole perturbation as error, within its bounds.
        let wrong = arm_error(&id, &p, &truth);
        assert!(wrong.mse > 0.0);
        assert!(wrong.rotation_deg <= o.max_yaw_deg + o.max_tilt_deg + 1e-9);
    }
}

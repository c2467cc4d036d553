//! Camera poses: where the virtual camera sits and how it is turned, relative to the object.

use nalgebra::{Isometry3, Point3 as NPoint3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::Intrinsics;
use crate::error::{Error, Result};

/// A camera pose: the rigid transform from the camera frame (OpenCV: x right, y down, z
/// forward, metres) to the object frame.
///
/// `camera_to_object * p_camera = p_object`; its translation is the camera centre (the eye) in
/// object coordinates, its rotation's columns are the camera axes in object coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Camera frame → object frame.
    pub camera_to_object: Isometry3<f64>,
}

impl Pose {
    /// The pose from a camera-to-object transform.
    #[must_use]
    pub fn new(camera_to_object: Isometry3<f64>) -> Self {
        Pose { camera_to_object }
    }

    /// A camera at `eye` looking at `target` (object frame, metres), turned so that `up` points
    /// up in the image (the camera's −y axis is `up` made orthogonal to the view direction).
    ///
    /// When the view direction is parallel to `up` (looking straight down, say) `up` carries
    /// no roll information; the world axis least aligned with the view direction is used
    /// instead, so the result is still a valid rotation. Fails when `eye == target` or an input
    /// is not finite or `up` is zero.
    pub fn look_at(eye: [f64; 3], target: [f64; 3], up: [f64; 3]) -> Result<Pose> {
        let eye = Vector3::from(eye);
        let target = Vector3::from(target);
        let up = Vector3::from(up);
        if !(eye.iter().chain(target.iter()).chain(up.iter())).all(|c| c.is_finite()) {
            return Err(Error::invalid(
                "look_at",
                "eye, target and up must be finite",
            ));
        }
        let forward = target - eye;
        let dist = forward.norm();
        if dist <= 0.0 {
            return Err(Error::invalid("look_at", "eye and target coincide"));
        }
        if up.norm() <= 0.0 {
            return Err(Error::invalid("look_at", "up is the zero vector"));
        }
        let z = forward / dist;
        let up = fallback_up(z, up.normalize());
        // Right-handed camera frame with y down: x = z × up, y = z × x.
        let x = z.cross(&up).normalize();
        let y = z.cross(&x);
        let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
        let rotation = UnitQuaternion::from_rotation_matrix(&rot);
        Ok(Pose::new(Isometry3::from_parts(
            Translation3::from(eye),
            rotation,
        )))
    }

    /// The camera centre in the object frame, metres.
    #[must_use]
    pub fn eye(&self) -> [f64; 3] {
        self.camera_to_object.translation.vector.into()
    }

    /// The optical axis (camera +z) in the object frame, a unit vector.
    #[must_use]
    pub fn forward(&self) -> [f64; 3] {
        (self.camera_to_object.rotation * Vector3::z()).into()
    }

    /// Object frame → camera frame, the inverse transform.
    #[must_use]
    pub fn object_to_camera(&self) -> Isometry3<f64> {
        self.camera_to_object.inverse()
    }

    /// Maps a camera-frame point to the object frame.
    #[must_use]
    pub fn to_object(&self, p_camera: [f64; 3]) -> [f64; 3] {
        (self.camera_to_object * NPoint3::from(p_camera))
            .coords
            .into()
    }
}

/// `up` unless it is (nearly) parallel to the unit view direction `z`, else the world axis
/// least aligned with `z` (always at least ~55° away from it).
fn fallback_up(z: Vector3<f64>, up: Vector3<f64>) -> Vector3<f64> {
    // |sin| < 1e-6 means the cross product would lose nearly all its significant digits.
    if z.cross(&up).norm() > 1e-6 {
        return up;
    }
    let a = z.abs();
    if a.x <= a.y && a.x <= a.z {
        Vector3::x()
    } else if a.y <= a.z {
        Vector3::y()
    } else {
        Vector3::z()
    }
}

/// `n` cameras on the sphere of radius `distance` (metres) around the object-frame origin,
/// each looking at the origin with a random roll about its optical axis.
///
/// Directions are uniform on the sphere and rolls uniform in `[0, 2π)`, which together make
/// the camera rotations uniformly distributed over SO(3) — PCN's "uniformly random
/// rotations". Deterministic for a seed (ChaCha8). Fails when `distance` is not positive and
/// finite.
pub fn random_poses(n: usize, distance: f64, seed: u64) -> Result<Vec<Pose>> {
    if !(distance.is_finite() && distance > 0.0) {
        return Err(Error::invalid(
            "distance",
            format!("{distance} must be positive and finite"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let dir = uniform_direction(&mut rng);
            let roll = rng.random_range(0.0..std::f64::consts::TAU);
            random_pose(dir, roll, distance)
        })
        .collect()
}

/// Where random cameras may stand.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Viewpoints {
    /// Anywhere on the sphere, with a random roll: uniformly random rotations, PCN's protocol.
    #[default]
    Sphere,
    /// A band of elevations above the horizon of `up`, cameras upright (no roll), as a robot's
    /// or a tripod's camera looks at an object on a table. Directions are uniform by area
    /// within the band.
    Elevation {
        /// The object frame's up direction (need not be unit length; not zero).
        up: [f64; 3],
        /// Lowest elevation, degrees in `[-90, 90]` (0 = level with the object's centre).
        min_deg: f64,
        /// Highest elevation, degrees, `≥ min_deg` and `≤ 90`.
        max_deg: f64,
    },
}

impl Viewpoints {
    /// Checks the band: finite, ordered, within ±90°, a non-zero up vector.
    pub fn validate(&self) -> Result<()> {
        if let Viewpoints::Elevation {
            up,
            min_deg,
            max_deg,
        } = *self
        {
            let ok = up.iter().all(|c| c.is_finite())
                && Vector3::from(up).norm() > 0.0
                && (-90.0..=90.0).contains(&min_deg)
                && (-90.0..=90.0).contains(&max_deg)
                && min_deg <= max_deg;
            if !ok {
                return Err(Error::invalid(
                    "elevation",
                    format!(
                        "band {min_deg}..{max_deg} degrees about up {up:?}: need a non-zero up \
                         and -90 <= min <= max <= 90"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// `n` cameras at `distance` (metres) from the origin, looking at it, drawn from `viewpoints`.
///
/// [`Viewpoints::Sphere`] is [`random_poses`]. Deterministic for a seed (ChaCha8). Fails on a
/// bad distance or band.
pub fn sample_poses(
    viewpoints: &Viewpoints,
    n: usize,
    distance: f64,
    seed: u64,
) -> Result<Vec<Pose>> {
    viewpoints.validate()?;
    let (up, lo, hi) = match *viewpoints {
        Viewpoints::Sphere => return random_poses(n, distance, seed),
        Viewpoints::Elevation {
            up,
            min_deg,
            max_deg,
        } => (Vector3::from(up).normalize(), min_deg, max_deg),
    };
    if !(distance.is_finite() && distance > 0.0) {
        return Err(Error::invalid(
            "distance",
            format!("{distance} must be positive and finite"),
        ));
    }
    // An orthonormal frame (e1, e2, up) for the band.
    let helper = if up.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = helper.cross(&up).normalize();
    let e2 = up.cross(&e1);
    let (s_lo, s_hi) = (lo.to_radians().sin(), hi.to_radians().sin());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            // Uniform by area on the zone: the height sin(elevation) is uniform.
            let h: f64 = if s_hi > s_lo {
                rng.random_range(s_lo..=s_hi)
            } else {
                s_lo
            };
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let r = (1.0 - h * h).max(0.0).sqrt();
            let dir = e1 * (r * phi.cos()) + e2 * (r * phi.sin()) + up * h;
            let eye = dir * distance;
            Pose::look_at(eye.into(), [0.0; 3], up.into())
        })
        .collect()
}

/// A uniform unit vector: `z` uniform in [−1, 1] and azimuth uniform (Archimedes' theorem).
fn uniform_direction(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..=1.0);
    let phi = rng.random_range(0.0..std::f64::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(r * phi.cos(), r * phi.sin(), z)
}

/// The camera at `distance · dir` looking at the origin, rolled by `roll` radians.
fn random_pose(dir: Vector3<f64>, roll: f64, distance: f64) -> Result<Pose> {
    let eye = dir * distance;
    let base = Pose::look_at(eye.into(), [0.0; 3], [0.0, 0.0, 1.0])?;
    // Rolling about the camera's own z axis keeps the optical axis on the origin.
    let spin = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    let mut iso = base.camera_to_object;
    iso.rotation *= spin;
    Ok(Pose::new(iso))
}

/// The camera distance (metres) at which a bounding sphere of radius `radius` centred on the
/// optical axis fits inside the narrower field of view of `intrinsics`, enlarged by `margin`
/// (≥ 1, e.g. 1.1 leaves 10 % of slack around the silhouette).
///
/// The sphere seen from distance `d` subtends the half-angle `asin(r/d)`; it fits when that is
/// at most the half field of view `θ`, so `d = margin · r / sin θ`.
pub fn auto_distance(radius: f64, intrinsics: &Intrinsics, margin: f64) -> Result<f64> {
    intrinsics.validate()?;
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::invalid(
            "radius",
            format!("{radius} must be positive and finite"),
        ));
    }
    if !(margin.is_finite() && margin >= 1.0) {
        return Err(Error::invalid(
            "margin",
            format!("{margin} must be finite and at least 1"),
        ));
    }
    let half = intrinsics.min_half_fov();
    if half <= 0.0 {
        return Err(Error::invalid(
            "intrinsics",
            "the principal point lies on or outside the image border",
        ));
    }
    Ok(margin * radius / half.sin())
}

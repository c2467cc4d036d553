//! Shape completion for users: [`Completer`] turns a partial scan, in its own units and frame,
//! into a dense completed cloud with a normal per point.
//!
//! What happens to a cloud, in order (the same steps as training, see [`crate::data::frame`]):
//!
//! 1. When [`CompleterOptions::up`] is given, the cloud is rotated so that this direction
//!    becomes the model's up axis (+z, the convention of the training data).
//! 2. [`Normalization::from_partial`]: bounding-box centre to the origin, half-diagonal to 1.
//! 3. The cloud is resampled to [`CompleterOptions::input_points`] (the training input size;
//!    seeded, so the same cloud always gives the same output).
//! 4. The network runs (no gradient) on the chosen device.
//! 5. With [`CompleterOptions::keep_input`] (the default), in the model's frame: predicted
//!    points the camera saw to be empty are carved — with the camera known,
//!    [`carve::free_space`]; without, for a planar scan, those off its footprint
//!    ([`carve::planar_silhouette`]) — and the scan is merged in ([`merge_observed`]).
//! 6. Everything is mapped back: points by the inverse similarity and rotation, normals by the
//!    rotation, σ by the scale (so σ is in the scan's units).
//!
//! **Precision.** Steps 1, 2 and 6 compute in float64; only the cloud in the model's frame
//! (centred, unit size) is float32. Give float64 positions ([`Completer::complete_f64`],
//! [`Coords::F64`], or a [`PointCloud`](crate::PointCloud) read from a float64 file through
//! [`PointCloud::coords`](crate::PointCloud::coords)) and the [`Completion`] carries float64
//! positions too (`fine_f64`, `coarse_f64`): a scan around 1e6 m (UTM-like) comes back with
//! the model's own precision (about 1e-7 of the object's size), not float32's 0.0625 steps.
//!
//! A [`Completer`] is `Send + Sync`. Calls from several threads are serialised on its one
//! model: libtorch already spreads each forward over all intra-op threads, so running two at
//! once on one CPU would only make both slower. For throughput, give many clouds to
//! [`Completer::complete_batch`], which stacks them into device batches.

use std::path::Path;
use std::sync::Mutex;

use nalgebra::{Rotation3, Unit, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{nn, Device, Kind, Tensor};

use crate::cloud::{round_points, validate, validate_f64, Coords, Point3, Point3d};
use crate::data::loader::resample;
use crate::data::Normalization;
use crate::error::{Error, Result};
use crate::model::checkpoint::{load_checkpoint, load_checkpoint_bytes, read_metadata_bytes};
use crate::model::{Gascn, ModelConfig, Precision};

/// The bundled default model: the `cpu` preset (1,024 coarse points, 16,384 fine points with
/// a unit normal each) with its coarse FC widened to 1,024, 1,024 (5.10M parameters), trained
/// on procedural shapes and 33 of the YCB development meshes under randomised camera protocols
/// (`scripts/train-default`; accuracy per group and how it was trained in `MODEL_CARD.md` at
/// the repository root).
pub const DEFAULT_MODEL: &[u8] = include_bytes!("../../models/gascn-cpu-default.safetensors");
/// The name of [`DEFAULT_MODEL`] in messages.
pub const DEFAULT_MODEL_NAME: &str = "gascn-cpu-default";

/// How a [`Completer`] prepares clouds and runs the network.
#[derive(Debug, Clone, PartialEq)]
pub struct CompleterOptions {
    /// `auto` (CUDA when libtorch sees a GPU, else CPU), `cpu`, `cuda` or `cuda:N`.
    pub device: String,
    /// Resample every input to this many points before the network (default 2,048, the
    /// training size); `None` feeds each cloud as it is (batches are then padded and masked).
    pub input_points: Option<usize>,
    /// The scan's up direction (any length, in the scan's frame), e.g. minus gravity from the
    /// robot's IMU. `None`: the scan is already z-up, like the training data.
    pub up: Option<[f32; 3]>,
    /// Arithmetic of the network's Linear layers (default fp32).
    pub precision: Precision,
    /// Clouds per forward pass in [`Completer::complete_batch`] (default 8).
    pub batch_size: usize,
    /// Seed of the input resampling (default 0).
    pub seed: u64,
    /// Put the observed points back: where the scan has returns, the output holds the scan's
    /// own points instead of the network's guess of them, at the same output size
    /// ([`merge_observed`], in the model's frame; observed points come back exactly as they
    /// were given). Default true: on the cross-protocol test set it lowers CD-L1/diag and
    /// raises F@1 % diag in every group and protocol, for every model measured (MODEL_CARD.md).
    /// A planar scan's predicted points off its footprint are carved first
    /// ([`carve::planar_silhouette`]). False gives the network's raw output.
    pub keep_input: bool,
}

impl Default for CompleterOptions {
    fn default() -> Self {
        CompleterOptions {
            device: "auto".into(),
            input_points: Some(2048),
            up: None,
            precision: Precision::Fp32,
            batch_size: 8,
            seed: 0,
            keep_input: true,
        }
    }
}

/// One completed cloud, in the input's units and frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    /// `P_c`, the coarse cloud `[M, 3]`.
    pub coarse: Vec<Point3>,
    /// `P_f`, the dense completed cloud `[M·g², 3]`.
    pub fine: Vec<Point3>,
    /// `P_c` in float64 `[M, 3]`, when the input was float64 (`coarse` is it rounded).
    pub coarse_f64: Option<Vec<Point3d>>,
    /// `P_f` in float64 `[M·g², 3]`, when the input was float64 (`fine` is it rounded).
    pub fine_f64: Option<Vec<Point3d>>,
    /// With [`CompleterOptions::keep_input`]: how many points at the end of `fine` are the
    /// scan's own (the rest are predicted); 0 otherwise.
    pub observed: usize,
    /// Unit normal of each fine point `[M·g², 3]`: the learned normal of the coarse point whose
    /// grid patch the point grew from (Eq. 10). `None` for the folding decoder, which has none.
    pub normals: Option<Vec<Point3>>,
    /// Unit normal of each coarse point `[M, 3]` (adaptive-grid decoder only).
    pub coarse_normals: Option<Vec<Point3>>,
    /// σ of each coarse point's grid patch `[M]`, in the input's units (adaptive-grid only).
    pub sigma: Option<Vec<f32>>,
    /// Number of points of the input cloud.
    pub input_points: usize,
}

/// The model-side state, behind the [`Completer`]'s lock.
struct Inner {
    model: Gascn,
    _vs: nn::VarStore,
}

/// A loaded model that completes clouds. See the [module docs](self).
pub struct Completer {
    inner: Mutex<Inner>,
    config: ModelConfig,
    options: CompleterOptions,
    device: Device,
    name: String,
}

impl std::fmt::Debug for Completer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Completer")
            .field("model", &self.name)
            .field("device", &self.device)
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl Completer {
    /// Loads a checkpoint written by training (`best.safetensors`, `last.safetensors`) or by
    /// [`crate::model::save_checkpoint`].
    ///
    /// # Errors
    /// [`Error::Io`] / [`Error::Format`] naming the file; [`Error::InvalidArgument`] for
    /// invalid options.
    pub fn from_checkpoint(path: impl AsRef<Path>, options: CompleterOptions) -> Result<Self> {
        let path = path.as_ref();
        let device = prepare(&options)?;
        let (vs, config, model) = load_checkpoint(path, device)?;
        Self::assemble(
            vs,
            config,
            model,
            options,
            device,
            path.display().to_string(),
        )
    }

    /// Loads the bundled default model ([`DEFAULT_MODEL`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for invalid options; [`Error::Torch`] from libtorch.
    pub fn default_model(options: CompleterOptions) -> Result<Self> {
        let device = prepare(&options)?;
        let (vs, config, model) = load_checkpoint_bytes(DEFAULT_MODEL, DEFAULT_MODEL_NAME, device)?;
        Self::assemble(
            vs,
            config,
            model,
            options,
            device,
            DEFAULT_MODEL_NAME.into(),
        )
    }

    /// The metadata stored with the bundled default model (training command, data, epochs).
    ///
    /// # Errors
    /// [`Error::Format`] if the embedded bytes are corrupt (a broken build).
    pub fn default_model_metadata() -> Result<std::collections::BTreeMap<String, String>> {
        read_metadata_bytes(DEFAULT_MODEL, DEFAULT_MODEL_NAME)
    }

    fn assemble(
        vs: nn::VarStore,
        config: ModelConfig,
        mut model: Gascn,
        options: CompleterOptions,
        device: Device,
        name: String,
    ) -> Result<Self> {
        model.set_precision(options.precision);
        // A completer never trains: bf16 weights once, not on every call.
        model.freeze_for_inference()?;
        Ok(Completer {
            inner: Mutex::new(Inner { model, _vs: vs }),
            config,
            options,
            device,
            name,
        })
    }

    /// The network's configuration.
    #[must_use]
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The options this completer was built with.
    #[must_use]
    pub fn options(&self) -> &CompleterOptions {
        &self.options
    }

    /// The device the network runs on.
    #[must_use]
    pub fn device(&self) -> Device {
        self.device
    }

    /// The checkpoint's path, or [`DEFAULT_MODEL_NAME`].
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The fewest input points a cloud may have (`k + 1` for the GAT encoder's graph).
    #[must_use]
    pub fn min_points(&self) -> usize {
        self.config.min_points() as usize
    }

    /// Completes one cloud of any size ≥ [`Completer::min_points`].
    ///
    /// # Shapes
    /// `points [N, 3]` in any units → [`Completion`] in the same units and frame.
    ///
    /// # Errors
    /// [`Error::EmptyCloud`], [`Error::NonFinite`] or [`Error::InvalidArgument`] (too few
    /// points, all points coincide) for unusable input; [`Error::Torch`] from libtorch.
    pub fn complete(&self, points: &[Point3]) -> Result<Completion> {
        self.complete_coords(Coords::F32(points))
    }

    /// [`Completer::complete`] of float64 positions: the maps into the model's frame and back
    /// run in float64, and the [`Completion`] has `fine_f64` and `coarse_f64`.
    ///
    /// # Errors
    /// As [`Completer::complete`].
    pub fn complete_f64(&self, points: &[Point3d]) -> Result<Completion> {
        self.complete_coords(Coords::F64(points))
    }

    /// [`Completer::complete`] of float32 or float64 positions (float64 ones give a float64
    /// [`Completion`] too), e.g. `completer.complete_coords(cloud.coords())`.
    ///
    /// # Errors
    /// As [`Completer::complete`].
    pub fn complete_coords(&self, points: Coords<'_>) -> Result<Completion> {
        self.complete_seen_from(points, None)
    }

    /// [`Completer::complete_coords`] of a scan whose camera centre is known (in the scan's
    /// frame and units: a robot's camera pose; the origin for a cloud in the camera's own
    /// frame): predicted points in space the camera saw to be empty — in front of the
    /// observed surface, or where it saw only background — are replaced by the scan like the
    /// observed region ([`carve::free_space`]). `None` is [`Completer::complete_coords`].
    ///
    /// # Errors
    /// As [`Completer::complete`]; [`Error::InvalidArgument`] when a camera is given without
    /// [`CompleterOptions::keep_input`] (the raw output keeps every predicted point) or when
    /// the scan cannot have been taken from it (points behind it).
    pub fn complete_seen_from(
        &self,
        points: Coords<'_>,
        camera: Option<Point3d>,
    ) -> Result<Completion> {
        let prepared = self.prepare_cloud(points, camera)?;
        let mut out = self.run(std::slice::from_ref(&prepared))?;
        Ok(out.remove(0))
    }

    /// Completes many clouds of different sizes, [`CompleterOptions::batch_size`] per forward
    /// pass. Each cloud gets its own result, so one unusable cloud does not fail the others;
    /// results are in input order and equal what [`Completer::complete`] gives each cloud.
    pub fn complete_batch(&self, clouds: &[&[Point3]]) -> Vec<Result<Completion>> {
        let coords: Vec<Coords<'_>> = clouds.iter().map(|c| Coords::F32(c)).collect();
        self.complete_batch_coords(&coords)
    }

    /// [`Completer::complete_batch`] of clouds of either precision (each result as
    /// [`Completer::complete_coords`] gives it).
    pub fn complete_batch_coords(&self, clouds: &[Coords<'_>]) -> Vec<Result<Completion>> {
        self.complete_batch_seen_from(clouds, &[])
    }

    /// [`Completer::complete_batch_coords`] with each cloud's camera centre
    /// ([`Completer::complete_seen_from`]): `cameras` is empty (none known) or one entry per
    /// cloud; a wrong length fails every cloud.
    pub fn complete_batch_seen_from(
        &self,
        clouds: &[Coords<'_>],
        cameras: &[Option<Point3d>],
    ) -> Vec<Result<Completion>> {
        if !cameras.is_empty() && cameras.len() != clouds.len() {
            let msg = format!("{} cameras for {} clouds", cameras.len(), clouds.len());
            return clouds
                .iter()
                .map(|_| Err(Error::invalid("cameras", msg.clone())))
                .collect();
        }
        let mut results: Vec<Option<Result<Completion>>> =
            (0..clouds.len()).map(|_| None).collect();
        let mut ready: Vec<(usize, Prepared)> = Vec::new();
        for (i, c) in clouds.iter().enumerate() {
            match self.prepare_cloud(*c, cameras.get(i).copied().flatten()) {
                Ok(p) => ready.push((i, p)),
                Err(e) => results[i] = Some(Err(e)),
            }
        }
        for chunk in ready.chunks(self.options.batch_size.max(1)) {
            let prepared: Vec<Prepared> = chunk.iter().map(|(_, p)| p.clone()).collect();
            match self.run(&prepared) {
                Ok(done) => {
                    for ((i, _), c) in chunk.iter().zip(done) {
                        results[*i] = Some(Ok(c));
                    }
                }
                Err(e) => {
                    let msg = e.to_string();
                    for (i, _) in chunk {
                        results[*i] = Some(Err(Error::invalid("batch", msg.clone())));
                    }
                }
            }
        }
        results
            .into_iter()
            .map(|r| r.unwrap_or_else(|| Err(Error::invalid("batch", "not completed"))))
            .collect()
    }

    /// Steps 1–3 of the module docs, in float64 until the cloud is in the model's frame.
    fn prepare_cloud(&self, points: Coords<'_>, camera: Option<Point3d>) -> Result<Prepared> {
        if camera.is_some() && !self.options.keep_input {
            return Err(Error::invalid(
                "camera",
                "carving free space replaces predicted points by the scan: it needs keep_input \
                 (the raw output keeps every predicted point)",
            ));
        }
        if let Some(c) = camera {
            if !c.iter().all(|x| x.is_finite()) {
                return Err(Error::invalid("camera", format!("{c:?} is not finite")));
            }
        }
        match points {
            Coords::F32(p) => validate(p, "points")?,
            Coords::F64(p) => validate_f64(p, "points")?,
        }
        let min = self.min_points();
        if points.len() < min {
            return Err(Error::invalid(
                "points",
                format!(
                    "{} points; this model needs at least {min} (its kNN graph has k = {})",
                    points.len(),
                    self.config.k
                ),
            ));
        }
        let rotation = match self.options.up {
            None => None,
            Some(up) => Some(up_rotation(up)?),
        };
        let mut exact = points.to_f64();
        if let Some(r) = &rotation {
            for p in &mut exact {
                *p = rotate(r, *p);
            }
        }
        let norm = Normalization::from_partial_f64(&exact)?;
        let full: Vec<Point3> = exact.iter().map(|&p| norm.apply_f64(p)).collect();
        let mut local = full.clone();
        if let Some(n) = self.options.input_points {
            // Seeded by the options only, so one cloud always gives one answer. A uniform draw
            // of the scan's points, as in training. Measured and not adopted (session 7):
            // drawing them evenly over the space the scan occupies (`subsample::spread_evenly`)
            // helped the validation split (raw CD-L1/diag ×1e3 / F@1 % diag 13.29 / 0.566 →
            // 13.21 / 0.569) but not the cross-protocol set (delivered 12.37 / 0.616 → 12.40 /
            // 0.617, flat objects 16.39 → 16.80, real YCB objects 16.87 → 17.15): the network
            // is trained on the camera's density and keeps wanting it.
            let mut rng = ChaCha8Rng::seed_from_u64(self.options.seed);
            local = resample(&local, n.max(min), &mut rng);
        }
        let observed = self.options.keep_input.then(|| (full, points.to_f64()));
        // The camera into the model's frame in float64 (it may be far from the scan's centre).
        let camera = camera.map(|c| {
            let c = match &rotation {
                None => c,
                Some(r) => rotate(r, c),
            };
            [0, 1, 2].map(|d| (c[d] - norm.center[d]) / norm.scale)
        });
        Ok(Prepared {
            observed,
            camera,
            points: local,
            norm,
            rotation,
            input_points: points.len(),
            f64_output: points.is_f64(),
        })
    }

    /// Steps 4–5 for clouds already prepared.
    fn run(&self, clouds: &[Prepared]) -> Result<Vec<Completion>> {
        let b = clouds.len();
        let n = clouds.iter().map(|c| c.points.len()).max().unwrap_or(0);
        let mut flat = vec![0f32; b * n * 3];
        let mut lengths = Vec::with_capacity(b);
        for (i, c) in clouds.iter().enumerate() {
            for (j, p) in c.points.iter().enumerate() {
                flat[(i * n + j) * 3..(i * n + j) * 3 + 3].copy_from_slice(p);
            }
            lengths.push(c.points.len() as i64);
        }
        let uniform = lengths.iter().all(|&l| l == n as i64);
        let input = Tensor::f_from_slice(&flat)?
            .f_view([b as i64, n as i64, 3])?
            .f_to(self.device)?;
        let inner = self
            .inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let out = tch::no_grad(|| {
            inner
                .model
                .forward(&input, if uniform { None } else { Some(&lengths) })
        })?;
        drop(inner);
        let coarse = to_points(&out.coarse)?;
        let fine = to_points(&out.fine)?;
        let normals = out.normals.as_ref().map(to_points).transpose()?;
        let sigma = out.sigma.as_ref().map(to_values).transpose()?;
        let m = self.config.coarse as usize;
        let f = self.config.fine_points() as usize;
        let per_patch = f / m;
        let mut done = Vec::with_capacity(b);
        for (i, c) in clouds.iter().enumerate() {
            // Back into the scan's frame in float64: the centre may be far from the origin.
            let back = |p: Point3| {
                let q = c.norm.invert_f64(p);
                match &c.rotation {
                    None => q,
                    Some(r) => rotate_inverse(r, q),
                }
            };
            let turn = |v: Point3| match &c.rotation {
                None => v,
                Some(r) => rotate_inverse(r, v.map(f64::from)).map(|x| x as f32),
            };
            let coarse_i: Vec<Point3d> = coarse[i * m..(i + 1) * m]
                .iter()
                .map(|&p| back(p))
                .collect();
            let coarse_normals = normals.as_ref().map(|nv| {
                nv[i * m..(i + 1) * m]
                    .iter()
                    .map(|&v| turn(v))
                    .collect::<Vec<_>>()
            });
            let mut fine_normals = coarse_normals.as_ref().map(|cn| {
                cn.iter()
                    .flat_map(|v| std::iter::repeat_n(*v, per_patch))
                    .collect::<Vec<_>>()
            });
            let fine_local = &fine[i * f..(i + 1) * f];
            let mut observed = 0;
            let fine_i: Vec<Point3d> = match &c.observed {
                None => fine_local.iter().map(|&p| back(p)).collect(),
                Some((scan_local, scan_exact)) => {
                    // Merged in the model's frame (unit scale, so the radius rule holds for
                    // any units); observed points are then the caller's own coordinates.
                    // The camera's own free space when it is known; otherwise, for a planar
                    // scan, the scan's footprint in its plane (carve.rs).
                    let carved = match c.camera {
                        Some(cam) => Some(carve::free_space(fine_local, scan_local, cam)?),
                        None => carve::planar_silhouette(fine_local, scan_local)?,
                    };
                    let merged = merge_observed(
                        fine_local,
                        fine_normals.as_deref(),
                        scan_local,
                        None,
                        carved.as_deref(),
                        self.options.seed,
                    )?;
                    observed = merged.source.len();
                    fine_normals = merged.normals;
                    let mut out: Vec<Point3d> = merged.points[..merged.predicted]
                        .iter()
                        .map(|&p| back(p))
                        .collect();
                    out.extend(merged.source.iter().map(|&j| scan_exact[j]));
                    out
                }
            };
            let sigma_i = sigma.as_ref().map(|s| {
                s[i * m..(i + 1) * m]
                    .iter()
                    .map(|&v| (f64::from(v) * c.norm.scale) as f32)
                    .collect()
            });
            done.push(Completion {
                coarse: round_points(&coarse_i),
                fine: round_points(&fine_i),
                coarse_f64: c.f64_output.then_some(coarse_i),
                fine_f64: c.f64_output.then_some(fine_i),
                observed,
                normals: fine_normals,
                coarse_normals,
                sigma: sigma_i,
                input_points: c.input_points,
            });
        }
        Ok(done)
    }
}

/// A cloud in the model's frame, with the maps back.
#[derive(Debug, Clone)]
struct Prepared {
    points: Vec<Point3>,
    /// With `keep_input`: the whole scan in the model's frame, and as given (float64).
    observed: Option<(Vec<Point3>, Vec<Point3d>)>,
    /// The camera centre in the model's frame, when known.
    camera: Option<[f64; 3]>,
    norm: Normalization,
    rotation: Option<Rotation3<f64>>,
    input_points: usize,
    /// The input was float64: the completion gets float64 positions too.
    f64_output: bool,
}

fn prepare(options: &CompleterOptions) -> Result<Device> {
    if options.batch_size == 0 {
        return Err(Error::invalid("batch_size", "must be at least 1"));
    }
    if options.input_points == Some(0) {
        return Err(Error::invalid(
            "input_points",
            "must be at least 1 (or None)",
        ));
    }
    if let Some(up) = options.up {
        up_rotation(up)?;
    }
    let device = crate::device::parse_device(&options.device)?;
    if device == Device::Cpu {
        crate::memory::reuse_freed_memory();
    }
    Ok(device)
}

/// The rotation taking `up` onto +z (float64: it turns positions that may be far from the
/// origin).
fn up_rotation(up: [f32; 3]) -> Result<Rotation3<f64>> {
    let v = Vector3::from(up.map(f64::from));
    let len = v.norm();
    if !(len.is_finite() && len > 1e-12) {
        return Err(Error::invalid(
            "up",
            format!("{up:?} is not a direction (zero or non-finite)"),
        ));
    }
    let z = Vector3::z();
    Ok(Rotation3::rotation_between(&v, &z).unwrap_or_else(|| {
        // Antiparallel: half a turn about x.
        Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::x()), std::f64::consts::PI)
    }))
}

fn rotate(r: &Rotation3<f64>, p: Point3d) -> Point3d {
    let q = r * Vector3::from(p);
    [q.x, q.y, q.z]
}

fn rotate_inverse(r: &Rotation3<f64>, p: Point3d) -> Point3d {
    let q = r.inverse_transform_vector(&Vector3::from(p));
    [q.x, q.y, q.z]
}

fn to_values(t: &Tensor) -> Result<Vec<f32>> {
    let flat = t
        .f_to(Device::Cpu)?
        .f_to_kind(Kind::Float)?
        .f_contiguous()?
        .f_reshape([-1])?;
    Ok(Vec::<f32>::try_from(&flat)?)
}

fn to_points(t: &Tensor) -> Result<Vec<Point3>> {
    Ok(to_values(t)?
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect())
}

pub mod carve;
pub mod merge;
pub use merge::{merge_observed, Merged};

#[cfg(test)]
mod tests;

//! The adaptive grid of GASCN §3.2.2 "Calculate Neighbors by Surface Normals": every coarse
//! point `p` with surface normal `n` and scale factor `σ` (§3.2.3) is replaced by a `g × g`
//! square patch of points lying in the plane through `p` orthogonal to `n`.
//!
//! The paper's four steps, for one coarse point:
//!
//! 1. **Sampling** (eq. "Meshgrid"): `(X, Y)` is a `g × g` square grid of side `l` centred at
//!    the origin, `Z = 0`. "Of size `l`" is read as *corner to corner along an axis*: each axis
//!    is `linspace(-l/2, l/2, g)`, so the coordinate of index `i` is
//!    `l · (2i − (g−1)) / (2(g−1))` (and `0` when `g = 1`). That symmetric form makes
//!    `X_{g−1−i} = −X_i` exactly in floating point, so every patch is centred on `p`.
//! 2. **Scaling**: `x = σ·X`, `y = σ·Y`.
//! 3. **Rotation** taking the patch normal `ẑ` onto `n̂ = n/|n|`: the paper's axis-angle form
//!    `k = ẑ × n̂`, `θ = arccos(n_z)` and Rodrigues' formula, which we evaluate in the closed
//!    form below (no trigonometry, and defined at `n̂ = −ẑ`).
//! 4. **Translation** by `p`.
//!
//! # The equations
//!
//! This is the one place the math is written down; the SIMD kernel ([`densify`]), its scalar
//! twin ([`densify_scalar`]), [`rotation_z_to`] and the tch version ([`tensor::densify`],
//! [`tensor::rotation_z_to`]) all implement exactly these formulas.
//!
//! Let `n̂ = (nx, ny, nz)` be the unit normal and `c = nz = cos θ`. With `v = ẑ × n̂ =
//! (−ny, nx, 0)` (so `|v| = sin θ`), Rodrigues' `R = I + sin θ [k̂]× + (1 − cos θ)[k̂]×²`
//! equals `R = I + [v]× + [v]×² / (1 + c)`. Writing it out, with a sign `t` and a factor `K`
//!
//! ```text
//!   t = +1, K = 1 / (1 + c)     when c > −1 + FLIP_EPS   (the paper's rotation)
//!   t = −1, K = 1 / (1 − c)     when c ≤ −1 + FLIP_EPS   (n̂ ≈ −ẑ, see below)
//!
//!        ⎡ 1 − K·nx²    −t·K·nx·ny     nx ⎤
//!   R =  ⎢ −K·nx·ny     t·(1 − K·ny²)  ny ⎥        R·ẑ = n̂,  RᵀR = I,  det R = 1
//!        ⎣ −t·nx        −ny            nz ⎦
//! ```
//!
//! and a grid sample `(X, Y)` of the coarse point `p` with scale `σ` lands at
//! `q = p + R·(σX, σY, 0) = p + X·(σ·a) + Y·(σ·b)`, where `a` and `b` are the first two
//! columns of `R`:
//!
//! ```text
//!   qx = px + σ·( X·(1 − K·nx²)  −  Y·t·K·nx·ny     )
//!   qy = py + σ·( −X·K·nx·ny     +  Y·t·(1 − K·ny²) )
//!   qz = pz − σ·( X·t·nx         +  Y·ny            )
//! ```
//!
//! *`t = +1`* is exactly the paper's minimal rotation about `k = ẑ × n̂` by `θ = arccos nz`; at
//! `n̂ = +ẑ` it is the identity ("if `k` is a zero vector, no rotation is needed"). For
//! `−1 + FLIP_EPS < c < 0` we compute `K` as `(1 − c)/(nx² + ny²)`, which equals `1/(1 + c)`
//! on the unit sphere but keeps `R` orthonormal to rounding where `1 + c` would lose digits.
//!
//! *`t = −1`* handles `n̂ ≈ −ẑ`, where the paper's axis `k` vanishes although a half-turn is
//! needed: first the rotation by π about the x-axis (`ẑ ↦ −ẑ`, `diag(1, −1, −1)`), then the
//! minimal rotation from `ẑ` to `(nx, −ny, −nz)` (which lies near `+ẑ`, so it is well
//! conditioned). At `n̂ = −ẑ` exactly this is `diag(1, −1, −1)`. The matrix is still a proper
//! rotation with `R·ẑ = n̂`, only the in-plane orientation ("twist") of the patch differs from
//! the minimal rotation's. No smooth choice exists on the whole sphere (hairy-ball theorem),
//! so the patch's twist jumps once, on the small circle `nz = −1 + FLIP_EPS` (about 0.8° from
//! `−ẑ`); the plane of the patch, and therefore the surface it samples, stays continuous. No
//! branch divides by less than `FLIP_EPS`, so nothing is NaN or infinite for any unit normal.
//!
//! # Output layout
//!
//! For `M` coarse points and `G = g²` samples each, the output holds `M·G` points, point-major:
//! all samples of coarse point 0, then of point 1, and so on. Sample `s = i·g + j` of a point
//! uses `(X_i, Y_j)`, i.e. row-major over `(i for X, j for Y)` — the order of
//! `meshgrid(x, y, indexing="ij")` flattened, as listed by [`GridConfig::offsets`].
//!
//! # Units
//!
//! `side` (`l`) is in the units of the model's frame; `σ` is a dimensionless factor, so a
//! patch spans `σ·l` along each axis and neighbouring samples are `σ·l/(g−1)` apart.

mod simd;
pub mod tensor;

#[cfg(test)]
mod tests;

use rayon::prelude::*;

use crate::cloud::{validate_finite, Point3};
use crate::error::{Error, Result};

/// Where the rotation switches to the flipped branch `t = −1`: normals with
/// `nz ≤ −1 + FLIP_EPS` (within about 0.8° of `−ẑ`). See the [module docs](self).
pub const FLIP_EPS: f32 = 1e-4;

/// The adaptive grid's shape: a `size × size` square patch of side `side` per coarse point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridConfig {
    /// `g`: samples per axis, so each coarse point becomes `g²` dense points. At least 1.
    pub size: usize,
    /// `l`: the patch's side before scaling by σ, corner sample to corner sample along one
    /// axis, in model units. Finite and positive.
    pub side: f32,
}

impl Default for GridConfig {
    /// The paper's default patch: `g = 4` (16 samples per coarse point), `l = 0.1`.
    fn default() -> Self {
        GridConfig { size: 4, side: 0.1 }
    }
}

impl GridConfig {
    /// The preset used for the bottle category: `g = 3` (9 samples), `l = 0.1`.
    pub const BOTTLE: GridConfig = GridConfig { size: 3, side: 0.1 };

    /// `g²`, the number of dense points produced per coarse point.
    ///
    /// # Example
    /// ```
    /// use gascn_core::grid::GridConfig;
    /// assert_eq!(GridConfig::default().samples_per_point(), 16);
    /// assert_eq!(GridConfig::BOTTLE.samples_per_point(), 9);
    /// ```
    #[must_use]
    pub fn samples_per_point(&self) -> usize {
        self.size * self.size
    }

    /// The coordinate of index `i` along one axis: `linspace(-l/2, l/2, g)[i]`, computed as
    /// `l·(2i − (g−1)) / (2(g−1))` so that the grid is exactly symmetric about 0.
    fn coord(&self, i: usize) -> f32 {
        if self.size <= 1 {
            return 0.0;
        }
        let g1 = (self.size - 1) as f32;
        self.side * ((2.0 * i as f32 - g1) / (2.0 * g1))
    }

    /// The unscaled, unrotated grid `(X, Y)` (step 1 of the paper), `[g², 2]`, in output
    /// order: entry `i·g + j` is `(X_i, Y_j)` with both axes `linspace(-l/2, l/2, g)`.
    ///
    /// # Example
    /// ```
    /// use gascn_core::grid::GridConfig;
    /// let off = GridConfig { size: 3, side: 0.2 }.offsets();
    /// assert_eq!(off.len(), 9);
    /// let want = [[-0.1, -0.1], [-0.1, 0.0], [-0.1, 0.1], [0.0, -0.1]];
    /// for (got, want) in off.iter().zip(want) {
    ///     assert!((got[0] - want[0]).abs() < 1e-7 && (got[1] - want[1]).abs() < 1e-7);
    /// }
    /// ```
    #[must_use]
    pub fn offsets(&self) -> Vec<[f32; 2]> {
        let g = self.size;
        (0..g * g)
            .map(|s| [self.coord(s / g), self.coord(s % g)])
            .collect()
    }

    /// Checks `size ≥ 1` and that `side` is finite and positive.
    ///
    /// # Example
    /// ```
    /// use gascn_core::grid::GridConfig;
    /// assert!(GridConfig::default().validate().is_ok());
    /// assert!(GridConfig { size: 0, side: 0.1 }.validate().is_err());
    /// assert!(GridConfig { size: 4, side: f32::NAN }.validate().is_err());
    /// # assert!((GridConfig::default().side - 0.1).abs() < 1e-9);
    /// ```
    pub fn validate(&self) -> Result<()> {
        if self.size == 0 {
            return Err(Error::invalid(
                "size",
                "the grid needs at least 1 sample per axis",
            ));
        }
        if !(self.side.is_finite() && self.side > 0.0) {
            return Err(Error::invalid(
                "side",
                format!("{}: the grid side must be finite and positive", self.side),
            ));
        }
        // The output index M·g² must fit; a g this large is a caller bug, not a grid.
        if self.size.checked_mul(self.size).is_none() {
            return Err(Error::invalid(
                "size",
                format!("{}: g² overflows", self.size),
            ));
        }
        Ok(())
    }

    /// Calls `f` with the axis coordinates `[X_0, …, X_{g−1}]` (the same list serves as `Y`).
    /// Uses a stack buffer up to `g = 64`, so the densification loop does not allocate.
    fn with_axis<R>(&self, f: impl FnOnce(&[f32]) -> R) -> R {
        const STACK: usize = 64;
        let g = self.size;
        if g <= STACK {
            let mut buf = [0.0f32; STACK];
            for (i, x) in buf[..g].iter_mut().enumerate() {
                *x = self.coord(i);
            }
            f(&buf[..g])
        } else {
            let v: Vec<f32> = (0..g).map(|i| self.coord(i)).collect();
            f(&v)
        }
    }
}

/// The per-point frame of THE equations: the first two columns `a`, `b` of `R` (the images of
/// `x̂`, `ŷ`) and `n̂` (the image of `ẑ`). `n` must be normalisable (checked by the callers).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub a: [f32; 3],
    pub b: [f32; 3],
    pub n: [f32; 3],
}

/// THE equations for one normal, in the exact operation order the SIMD kernel uses, so the
/// two agree bit for bit.
#[inline]
pub(crate) fn frame(n: [f32; 3]) -> Frame {
    let n2 = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
    let inv = 1.0 / n2.sqrt();
    let (nx, ny, c) = (n[0] * inv, n[1] * inv, n[2] * inv);
    let s = nx * nx + ny * ny;
    let (t, k) = if c > -1.0 + FLIP_EPS {
        (
            1.0,
            if c >= 0.0 {
                1.0 / (1.0 + c)
            } else {
                (1.0 - c) / s
            },
        )
    } else {
        (-1.0, 1.0 / (1.0 - c))
    };
    let kx = k * nx;
    let kxy = kx * ny;
    Frame {
        a: [1.0 - kx * nx, -kxy, -(t * nx)],
        b: [-(t * kxy), t * (1.0 - (k * ny) * ny), -ny],
        n: [nx, ny, c],
    }
}

/// The rotation `R` (row-major, `R[row][col]`) that takes the patch normal `ẑ` onto
/// `n̂ = n / |n|`, from [the equations](self#the-equations): the paper's minimal (Rodrigues)
/// rotation, or for `n̂` within [`FLIP_EPS`] of `−ẑ` the flipped branch. Its columns are the
/// images of `x̂`, `ŷ`, `ẑ`; `R·(σX, σY, 0) + p` is a dense point.
///
/// `n` need not be unit length. A normal that cannot be normalised (zero, subnormal, NaN or
/// infinite length) has no direction and gives a matrix of NaN; [`densify`] reports such
/// input as [`Error::InvalidArgument`] instead.
///
/// # Example
/// ```
/// use gascn_core::grid::rotation_z_to;
/// let n = [0.0, 3.0, 4.0]; // not unit: normalised inside to (0, 0.6, 0.8)
/// let r = rotation_z_to(n);
/// // The third column is R·ẑ = n̂.
/// for (row, want) in r.iter().zip([0.0, 0.6, 0.8]) {
///     assert!((row[2] - want).abs() < 1e-6);
/// }
/// // n̂ = −ẑ is the half-turn about x, not NaN.
/// let flip = rotation_z_to([0.0, 0.0, -1.0]);
/// assert!((flip[1][1] + 1.0).abs() < 1e-6 && (flip[2][2] + 1.0).abs() < 1e-6);
/// ```
#[must_use]
pub fn rotation_z_to(n: [f32; 3]) -> [[f32; 3]; 3] {
    if !normalisable(n) {
        return [[f32::NAN; 3]; 3];
    }
    let Frame { a, b, n } = frame(n);
    [[a[0], b[0], n[0]], [a[1], b[1], n[1]], [a[2], b[2], n[2]]]
}

/// Whether `n` has a direction we can compute in f32: `|n|²` finite, nonzero, not subnormal.
fn normalisable(n: [f32; 3]) -> bool {
    (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).is_normal()
}

/// Checks the inputs of every CPU densification entry point; returns `M·g²`.
fn validate(
    centers: &[Point3],
    normals: &[Point3],
    sigma: &[f32],
    cfg: &GridConfig,
) -> Result<usize> {
    cfg.validate()?;
    let m = centers.len();
    if normals.len() != m {
        return Err(Error::invalid(
            "normals",
            format!("{} normals for {m} centers", normals.len()),
        ));
    }
    if sigma.len() != m {
        return Err(Error::invalid(
            "sigma",
            format!("{} sigmas for {m} centers", sigma.len()),
        ));
    }
    // One branch-free pass accepts valid input; only on failure do we look for the first
    // problem to name it.
    let ok = centers
        .iter()
        .zip(normals)
        .zip(sigma)
        .fold(true, |ok, ((p, n), &s)| {
            let n2 = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
            // `normalisable(n)` and σ ≥ 0 finite, written as range checks.
            ok & (p[0].abs() <= f32::MAX)
                & (p[1].abs() <= f32::MAX)
                & (p[2].abs() <= f32::MAX)
                & (f32::MIN_POSITIVE..=f32::MAX).contains(&n2)
                & (0.0..=f32::MAX).contains(&s)
        });
    if !ok {
        first_problem(centers, normals, sigma)?;
    }
    m.checked_mul(cfg.samples_per_point())
        .ok_or_else(|| Error::invalid("centers", format!("{m} centers × g² overflows")))
}

/// The first invalid entry of same-length inputs, as the error that names it.
fn first_problem(centers: &[Point3], normals: &[Point3], sigma: &[f32]) -> Result<()> {
    validate_finite(centers, "centers")?;
    validate_finite(normals, "normals")?;
    if let Some(i) = normals.iter().position(|&n| !normalisable(n)) {
        return Err(Error::invalid(
            "normals",
            format!(
                "normal {i} = {:?} has no usable direction (|n|² is zero, subnormal or overflows f32)",
                normals[i]
            ),
        ));
    }
    if let Some(i) = sigma.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(Error::invalid(
            "sigma",
            format!(
                "sigma {i} = {}: scale factors must be finite and ≥ 0",
                sigma[i]
            ),
        ));
    }
    Ok(())
}

/// Coarse points per rayon task; below `PAR_MIN` points the kernel runs on the caller's thread.
const PAR_CHUNK: usize = 1024;
const PAR_MIN: usize = 4 * PAR_CHUNK;

/// Densifies coarse points into adaptive-grid patches (§3.2.2), writing into `out` without
/// allocating (for `g ≤ 64`): the form to call in a loop, e.g. once per frame of a manipulation
/// pipeline. Runs the SIMD kernel, in parallel over chunks of points when `M` is large.
///
/// # Shapes
/// `centers`, `normals`: `[M, 3]`; `sigma`: `[M]`; `out`: `[M·g², 3]`, point-major (see
/// [Output layout](self#output-layout)). Normals need not be unit length; they are normalised
/// here. `σ ≥ 0`, dimensionless; `centers` and `out` are in the caller's units.
///
/// # Errors
/// [`Error::InvalidArgument`] for an invalid `cfg`, mismatched lengths (including `out`), a
/// normal without direction or a negative or non-finite `σ`; [`Error::NonFinite`] for a NaN or
/// infinite center or normal coordinate. `out` is untouched on error.
///
/// # Example
/// ```
/// use gascn_core::grid::{densify_into, GridConfig};
/// let cfg = GridConfig::BOTTLE; // 3 × 3 samples, side 0.1
/// let mut out = vec![[0.0f32; 3]; 9];
/// densify_into(&[[1.0, 2.0, 3.0]], &[[1.0, 0.0, 0.0]], &[2.0], &cfg, &mut out)?;
/// // A normal along +x puts the patch in the plane x = 1, spanning σ·l = 0.2.
/// assert!(out.iter().all(|q| (q[0] - 1.0).abs() < 1e-6));
/// assert!((out[0][1] - 1.9).abs() < 1e-6 && (out[8][1] - 2.1).abs() < 1e-6);
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn densify_into(
    centers: &[Point3],
    normals: &[Point3],
    sigma: &[f32],
    cfg: &GridConfig,
    out: &mut [Point3],
) -> Result<()> {
    let total = validate(centers, normals, sigma, cfg)?;
    if out.len() != total {
        return Err(Error::invalid(
            "out",
            format!(
                "{} slots for {} centers × {} samples = {total}",
                out.len(),
                centers.len(),
                cfg.samples_per_point()
            ),
        ));
    }
    run_kernel(centers, normals, sigma, cfg, out);
    Ok(())
}

/// The SIMD kernel on validated input, in parallel chunks of points when `M` is large.
fn run_kernel(
    centers: &[Point3],
    normals: &[Point3],
    sigma: &[f32],
    cfg: &GridConfig,
    out: &mut [Point3],
) {
    let gg = cfg.samples_per_point();
    cfg.with_axis(|axis| {
        if centers.len() < PAR_MIN {
            simd::densify_kernel(centers, normals, sigma, axis, out);
        } else {
            out.par_chunks_mut(PAR_CHUNK * gg)
                .enumerate()
                .for_each(|(c, chunk)| {
                    let r = c * PAR_CHUNK..(c * PAR_CHUNK + PAR_CHUNK).min(centers.len());
                    simd::densify_kernel(
                        &centers[r.clone()],
                        &normals[r.clone()],
                        &sigma[r],
                        axis,
                        chunk,
                    );
                });
        }
    });
}

/// Densifies coarse points into adaptive-grid patches (§3.2.2) with the SIMD kernel: the
/// allocating form of [`densify_into`].
///
/// # Shapes
/// `centers`, `normals`: `[M, 3]`; `sigma`: `[M]` → `[M·g², 3]`, point-major: the `g²`
/// samples of coarse point 0 first, each point's samples row-major over `(X_i, Y_j)`.
///
/// # Errors
/// As [`densify_into`].
///
/// # Example
/// ```
/// use gascn_core::grid::{densify, GridConfig};
/// let cfg = GridConfig::default(); // 4 × 4 samples, side 0.1
/// let dense = densify(&[[0.0, 0.0, 0.0]], &[[0.0, 0.0, 1.0]], &[1.0], &cfg)?;
/// assert_eq!(dense.len(), 16);
/// // n = +ẑ: no rotation, sample 0 is the corner (X_0, Y_0) = (−l/2, −l/2).
/// assert!((dense[0][0] + 0.05).abs() < 1e-6 && (dense[0][1] + 0.05).abs() < 1e-6);
/// assert!(dense.iter().all(|q| q[2].abs() < 1e-7));
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn densify(
    centers: &[Point3],
    normals: &[Point3],
    sigma: &[f32],
    cfg: &GridConfig,
) -> Result<Vec<Point3>> {
    let total = validate(centers, normals, sigma, cfg)?;
    let mut out = vec![[0.0f32; 3]; total];
    run_kernel(centers, normals, sigma, cfg, &mut out);
    Ok(out)
}

/// The plain scalar twin of [`densify`]: one point at a time, no SIMD, no threads. Same
/// inputs, errors and output; the tests hold the SIMD kernel to it.
///
/// # Shapes
/// `centers`, `normals`: `[M, 3]`; `sigma`: `[M]` → `[M·g², 3]`, point-major.
///
/// # Errors
/// As [`densify_into`].
///
/// # Example
/// ```
/// use gascn_core::grid::{densify, densify_scalar, GridConfig};
/// let (p, n, s) = ([[0.5, -1.0, 2.0]], [[0.3, -0.2, 0.9]], [0.7]);
/// let a = densify_scalar(&p, &n, &s, &GridConfig::default())?;
/// let b = densify(&p, &n, &s, &GridConfig::default())?;
/// assert!(a.iter().zip(&b).all(|(x, y)| (0..3).all(|d| (x[d] - y[d]).abs() < 1e-6)));
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn densify_scalar(
    centers: &[Point3],
    normals: &[Point3],
    sigma: &[f32],
    cfg: &GridConfig,
) -> Result<Vec<Point3>> {
    let total = validate(centers, normals, sigma, cfg)?;
    let mut out = Vec::with_capacity(total);
    let axis: Vec<f32> = (0..cfg.size).map(|i| cfg.coord(i)).collect();
    for ((p, n), &s) in centers.iter().zip(normals).zip(sigma) {
        let f = frame(*n);
        let sa = f.a.map(|v| s * v);
        let sb = f.b.map(|v| s * v);
        for &x in &axis {
            for &y in &axis {
                out.push([0, 1, 2].map(|d| (p[d] + x * sa[d]) + y * sb[d]));
            }
        }
    }
    Ok(out)
}

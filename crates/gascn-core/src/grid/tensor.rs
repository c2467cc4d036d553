//! The adaptive grid as differentiable tch ops, for the decoder inside the network.
//!
//! Same formulas, same output order as the CPU kernel ([the equations](super#the-equations),
//! [output layout](super#output-layout)). Everything is plain elementwise tch ops on the
//! inputs' device, so autograd flows to centers, normals and σ; the only host data is the
//! constant `g²` grid offsets, copied to the device once per call. Every branch of the
//! equations is evaluated everywhere and picked with `where`; each branch's denominator is
//! replaced by 1 where that branch is not selected, so neither values nor gradients overflow
//! (a `where` passes `0 · ∞ = NaN` back into an unselected branch otherwise).

use tch::{Device, Kind, Tensor};

use super::{GridConfig, FLIP_EPS};
use crate::error::{Error, Result};

/// Floor on `|n|` before normalising, as in `F.normalize`: a zero normal predicted by the
/// network maps to a finite (if meaningless) frame instead of NaN.
const NORM_EPS: f64 = 1e-12;

fn describe(t: &Tensor) -> String {
    match t.f_kind() {
        Ok(k) => format!("{:?} {k:?} on {:?}", t.size(), t.device()),
        Err(_) => format!("{:?} (unknown dtype)", t.size()),
    }
}

fn float_kind(t: &Tensor, name: &'static str, expected: &str) -> Result<Kind> {
    match t.f_kind() {
        Ok(k @ (Kind::Float | Kind::Double | Kind::Half | Kind::BFloat16)) => Ok(k),
        _ => Err(Error::Shape {
            name,
            expected: expected.to_owned(),
            got: describe(t),
        }),
    }
}

fn same_kind_device(
    t: &Tensor,
    name: &'static str,
    expected: &str,
    kind: Kind,
    device: Device,
) -> Result<()> {
    if float_kind(t, name, expected)? != kind || t.device() != device {
        return Err(Error::Shape {
            name,
            expected: format!("{expected}, {kind:?} on {device:?} like `centers`"),
            got: describe(t),
        });
    }
    Ok(())
}

/// Columns `a`, `b` of `R` and the unit normal `n̂`, each `[..., 3]`, from normals `[..., 3]`.
fn frame(normals: &Tensor) -> Result<(Tensor, Tensor, Tensor)> {
    let norm = normals
        .f_norm_scalaropt_dim(2, [-1i64], true)?
        .f_clamp_min(NORM_EPS)?;
    let n = normals.f_div(&norm)?;
    let (nx, ny, c) = (n.f_select(-1, 0)?, n.f_select(-1, 1)?, n.f_select(-1, 2)?);
    let s = nx.f_mul(&nx)?.f_add(&ny.f_mul(&ny)?)?;

    let upper = c.f_gt(f64::from(-1.0 + FLIP_EPS))?; // t = +1
    let pos = c.f_ge(0.0)?; // K = 1/(1 + c)
    let mid = upper.f_logical_and(&pos.f_logical_not()?)?; // K = (1 − c)/(nx² + ny²)
    let flip = upper.f_logical_not()?; // t = −1, K = 1/(1 − c)
    let ones = c.f_ones_like()?;
    let one_plus_c = c.f_add_scalar(1.0)?;
    let one_minus_c = c.f_rsub_scalar(1.0)?;
    let k_pos = one_plus_c.f_where_self(&pos, &ones)?.f_reciprocal()?;
    let k_mid = one_minus_c.f_div(&s.f_where_self(&mid, &ones)?)?;
    let k_flip = one_minus_c.f_where_self(&flip, &ones)?.f_reciprocal()?;
    let k = k_pos.f_where_self(&pos, &k_mid.f_where_self(&upper, &k_flip)?)?;
    let t = Tensor::f_where_scalar(&upper, 1.0, -1.0)?.f_to_dtype(c.f_kind()?, false, false)?;

    let kx = k.f_mul(&nx)?;
    let kxy = kx.f_mul(&ny)?;
    let a = Tensor::f_stack(
        &[
            kx.f_mul(&nx)?.f_rsub_scalar(1.0)?,
            kxy.f_neg()?,
            t.f_mul(&nx)?.f_neg()?,
        ],
        -1,
    )?;
    let b1 = t.f_mul(&k.f_mul(&ny)?.f_mul(&ny)?.f_rsub_scalar(1.0)?)?;
    let b = Tensor::f_stack(&[t.f_mul(&kxy)?.f_neg()?, b1, ny.f_neg()?], -1)?;
    Ok((a, b, n))
}

/// The rotation matrices `R` with `R·ẑ = n̂` for a batch of normals, from
/// [the equations](super#the-equations), differentiable.
///
/// # Shapes
/// `normals`: `[..., 3]` (any float dtype, any device, need not be unit length) →
/// `[..., 3, 3]` with `R[..., row, col]`; columns are the images of `x̂`, `ŷ`, `ẑ`.
///
/// # Errors
/// [`Error::Shape`] when `normals` is not a float tensor with last dimension 3.
///
/// # Example
/// ```
/// use tch::Tensor;
/// let n = Tensor::from_slice(&[0.0f32, 0.0, -1.0, 0.0, 3.0, 4.0]).view([2, 3]);
/// let r = gascn_core::grid::tensor::rotation_z_to(&n)?; // [2, 3, 3]
/// assert_eq!(r.size(), [2, 3, 3]);
/// let z = r.select(2, 2); // third columns = n̂
/// let want = Tensor::from_slice(&[0.0f32, 0.0, -1.0, 0.0, 0.6, 0.8]).view([2, 3]);
/// assert!(z.allclose(&want, 1e-6, 1e-6, false));
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn rotation_z_to(normals: &Tensor) -> Result<Tensor> {
    const EXPECTED: &str = "[..., 3] float";
    float_kind(normals, "normals", EXPECTED)?;
    if normals.size().last() != Some(&3) {
        return Err(Error::Shape {
            name: "normals",
            expected: EXPECTED.to_owned(),
            got: describe(normals),
        });
    }
    let (a, b, n) = frame(normals)?;
    Ok(Tensor::f_stack(&[a, b, n], -1)?) // [..., 3 (row), 3 (col)]
}

/// Densifies a batch of coarse points into adaptive-grid patches (§3.2.2), differentiably:
/// the decoder's step from coarse points, normals and σ to the dense cloud.
///
/// # Shapes
/// `centers`: `[B, M, 3]`, `normals`: `[B, M, 3]` (need not be unit length; normalised with
/// the norm clamped at 1e-12), `sigma`: `[B, M]` or `[B, M, 1]` → `[B, M·g², 3]`, point-major
/// ([output layout](super#output-layout)). All three must share one float dtype and device;
/// the result is on that device. σ is not checked for sign here (inside the network it is
/// `exp` of a decoder output, §3.2.3); a negative σ mirrors the patch.
///
/// # Errors
/// [`Error::Shape`] for a wrong rank, size, dtype or device; [`Error::InvalidArgument`] for an
/// invalid `cfg`; [`Error::Torch`] if libtorch fails.
///
/// # Example
/// ```
/// use gascn_core::grid::{tensor, GridConfig};
/// use tch::{Kind, Tensor};
/// let centers = Tensor::zeros([1, 2, 3], (Kind::Float, tch::Device::Cpu));
/// let normals = Tensor::from_slice(&[0.0f32, 0.0, 1.0, 1.0, 0.0, 0.0]).view([1, 2, 3]);
/// let sigma = Tensor::ones([1, 2], (Kind::Float, tch::Device::Cpu));
/// let dense = tensor::densify(&centers, &normals, &sigma, &GridConfig::default())?;
/// assert_eq!(dense.size(), [1, 32, 3]);
/// // The second point's normal is +x: its 16 samples lie in the plane x = 0.
/// let x = dense.narrow(1, 16, 16).select(2, 0).abs().max().double_value(&[]);
/// assert!(x < 1e-7);
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn densify(
    centers: &Tensor,
    normals: &Tensor,
    sigma: &Tensor,
    cfg: &GridConfig,
) -> Result<Tensor> {
    const EXPECTED: &str = "[B, M, 3] float";
    let kind = float_kind(centers, "centers", EXPECTED)?;
    let size = centers.size();
    let &[b, m, 3] = size.as_slice() else {
        return Err(Error::Shape {
            name: "centers",
            expected: EXPECTED.to_owned(),
            got: describe(centers),
        });
    };
    let device = centers.device();
    same_kind_device(normals, "normals", EXPECTED, kind, device)?;
    if normals.size() != size {
        return Err(Error::Shape {
            name: "normals",
            expected: format!("[B, M, 3] = {size:?} like `centers`"),
            got: describe(normals),
        });
    }
    let sigma_expected = format!("[B, M] or [B, M, 1] with [B, M] = [{b}, {m}]");
    same_kind_device(sigma, "sigma", &sigma_expected, kind, device)?;
    let sigma = match sigma.size().as_slice() {
        [sb, sm] if (*sb, *sm) == (b, m) => sigma.f_unsqueeze(-1)?,
        [sb, sm, 1] if (*sb, *sm) == (b, m) => sigma.shallow_clone(),
        _ => {
            return Err(Error::Shape {
                name: "sigma",
                expected: sigma_expected,
                got: describe(sigma),
            })
        }
    }; // [B, M, 1]
    cfg.validate()?;
    let gg = i64::try_from(cfg.samples_per_point()).map_err(|_| {
        Error::invalid(
            "size",
            format!("{}: g² does not fit a tensor dimension", cfg.size),
        )
    })?;

    // The constant grid, [1, 1, G, 1] per axis, in output order.
    let offsets = cfg.offsets();
    let axis = |d: usize| -> Result<Tensor> {
        let v: Vec<f32> = offsets.iter().map(|o| o[d]).collect();
        Ok(Tensor::f_from_slice(&v)?
            .f_to_dtype(kind, false, false)?
            .f_to(device)?
            .f_view([1, 1, gg, 1])?)
    };
    let (x, y) = (axis(0)?, axis(1)?);

    let (a, bcol, _) = frame(normals)?; // [B, M, 3] each
    let sa = a.f_mul(&sigma)?.f_unsqueeze(2)?; // [B, M, 1, 3]
    let sb = bcol.f_mul(&sigma)?.f_unsqueeze(2)?;
    // q = (p + X·σa) + Y·σb                                           // [B, M, G, 3]
    let q = centers
        .f_unsqueeze(2)?
        .f_add(&x.f_mul(&sa)?)?
        .f_add(&y.f_mul(&sb)?)?;
    Ok(q.f_reshape([b, m * gg, 3])?) // [B, M·G, 3] dense points
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::StdRng, RngExt, SeedableRng};

    fn to_vec(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&t.to_kind(Kind::Float).reshape([-1])).expect("float tensor")
    }

    fn special_normals() -> Vec<[f32; 3]> {
        vec![
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1e-8, 0.0, -1.0],
            [0.0, 0.0, -1.0 + 1e-7],
            [0.01, 0.0, -1.0],  // just outside the flip cap
            [0.014, 0.0, -1.0], // near the boundary nz = −1 + FLIP_EPS
            [1.0, 0.0, 0.0],
            [0.0, -2.0, 0.0],
            [0.3, -0.4, 0.5],
        ]
    }

    fn random_inputs(rng: &mut StdRng, m: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f32>) {
        let mut normals = special_normals();
        while normals.len() < m {
            normals.push(std::array::from_fn(|_| rng.random_range(-1.0f32..1.0)));
        }
        normals.truncate(m);
        let centers = (0..m)
            .map(|_| std::array::from_fn(|_| rng.random_range(-2.0f32..2.0)))
            .collect();
        let sigma = (0..m).map(|_| rng.random_range(0.0f32..3.0)).collect();
        (centers, normals, sigma)
    }

    fn tensor3(v: &[[f32; 3]], b: i64, m: i64) -> Tensor {
        Tensor::from_slice(v.as_flattened()).view([b, m, 3])
    }

    #[test]
    fn matches_cpu_kernel() -> Result<()> {
        let mut rng = StdRng::seed_from_u64(7);
        let (b, m) = (2usize, 37usize);
        let (c, n, s) = random_inputs(&mut rng, b * m);
        for cfg in [
            GridConfig::default(),
            GridConfig::BOTTLE,
            GridConfig { size: 1, side: 0.3 },
        ] {
            let want = super::super::densify(&c, &n, &s, &cfg)?;
            let got = densify(
                &tensor3(&c, 2, 37),
                &tensor3(&n, 2, 37),
                &Tensor::from_slice(&s).view([2, 37]),
                &cfg,
            )?;
            assert_eq!(got.size(), [2, (m * cfg.samples_per_point()) as i64, 3]);
            let got = to_vec(&got);
            for (g, w) in got.iter().zip(want.as_flattened()) {
                assert!(
                    (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
                    "{g} vs {w} ({cfg:?})"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn sigma_with_trailing_one_and_double() -> Result<()> {
        let mut rng = StdRng::seed_from_u64(8);
        let (c, n, s) = random_inputs(&mut rng, 12);
        let cfg = GridConfig::default();
        let a = densify(
            &tensor3(&c, 3, 4),
            &tensor3(&n, 3, 4),
            &Tensor::from_slice(&s).view([3, 4]),
            &cfg,
        )?;
        let b = densify(
            &tensor3(&c, 3, 4).to_kind(Kind::Double),
            &tensor3(&n, 3, 4).to_kind(Kind::Double),
            &Tensor::from_slice(&s).view([3, 4, 1]).to_kind(Kind::Double),
            &cfg,
        )?;
        assert_eq!(b.kind(), Kind::Double);
        assert!(a.to_kind(Kind::Double).allclose(&b, 1e-5, 1e-5, false));
        Ok(())
    }

    #[test]
    fn rotation_matches_cpu() -> Result<()> {
        let mut rng = StdRng::seed_from_u64(9);
        let (_, n, _) = random_inputs(&mut rng, 40);
        let r = rotation_z_to(&Tensor::from_slice(n.as_flattened()).view([4, 10, 3]))?;
        assert_eq!(r.size(), [4, 10, 3, 3]);
        let got = to_vec(&r);
        for (i, ni) in n.iter().enumerate() {
            let want = super::super::rotation_z_to(*ni);
            for (g, w) in got[i * 9..i * 9 + 9].iter().zip(want.as_flattened()) {
                assert!((g - w).abs() < 1e-6, "normal {ni:?}: {g} vs {w}");
            }
        }
        Ok(())
    }

    #[test]
    fn gradients_are_finite_everywhere() -> Result<()> {
        // Every special normal (±ẑ, the flip cap and its boundary) and a zero normal.
        let mut normals = special_normals();
        normals.push([0.0, 0.0, 0.0]);
        let m = normals.len() as i64;
        let centers: Vec<[f32; 3]> = (0..m).map(|i| [i as f32, 0.5, -1.0]).collect();
        let c = tensor3(&centers, 1, m).set_requires_grad(true);
        let n = tensor3(&normals, 1, m).set_requires_grad(true);
        let s = Tensor::full([1, m], 0.7, (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let dense = densify(&c, &n, &s, &GridConfig::default())?;
        // A loss that depends on the patch's orientation, not only its (σ-free) centroid.
        dense.f_mul(&dense)?.f_sum(Kind::Float)?.f_backward()?;
        for (name, t) in [("centers", &c), ("normals", &n), ("sigma", &s)] {
            let g = to_vec(&t.grad());
            assert!(g.iter().all(|v| v.is_finite()), "{name} grad: {g:?}");
        }
        // σ's gradient is nonzero (the patch grows with σ).
        assert!(to_vec(&s.grad()).iter().all(|v| *v > 0.0));
        Ok(())
    }

    #[test]
    fn bad_shapes_are_errors() {
        let cfg = GridConfig::default();
        let f = |dims: &[i64]| Tensor::zeros(dims, (Kind::Float, Device::Cpu));
        let ok3 = f(&[2, 5, 3]);
        let ok2 = f(&[2, 5]);
        let cases = [
            (
                f(&[5, 3]),
                ok3.shallow_clone(),
                ok2.shallow_clone(),
                "centers",
            ),
            (
                f(&[2, 5, 4]),
                ok3.shallow_clone(),
                ok2.shallow_clone(),
                "centers",
            ),
            (
                ok3.shallow_clone(),
                f(&[2, 4, 3]),
                ok2.shallow_clone(),
                "normals",
            ),
            (
                ok3.shallow_clone(),
                ok3.shallow_clone(),
                f(&[2, 4]),
                "sigma",
            ),
            (
                ok3.shallow_clone(),
                ok3.shallow_clone(),
                f(&[2, 5, 2]),
                "sigma",
            ),
            (
                ok3.shallow_clone(),
                ok3.to_kind(Kind::Double),
                ok2.shallow_clone(),
                "normals",
            ),
            (
                ok3.to_kind(Kind::Int64),
                ok3.shallow_clone(),
                ok2.shallow_clone(),
                "centers",
            ),
        ];
        for (c, n, s, who) in cases {
            match densify(&c, &n, &s, &cfg) {
                Err(Error::Shape {
                    name,
                    expected,
                    got,
                }) => {
                    assert_eq!(name, who, "{expected} / {got}");
                    assert!(expected.starts_with('['), "{expected}");
                }
                other => panic!("{who}: expected a shape error, got {other:?}"),
            }
        }
        assert!(matches!(
            densify(&ok3, &ok3, &ok2, &GridConfig { size: 0, side: 0.1 }),
            Err(Error::InvalidArgument { name: "size", .. })
        ));
        assert!(matches!(
            rotation_z_to(&f(&[4, 2])),
            Err(Error::Shape {
                name: "normals",
                ..
            })
        ));
        assert!(matches!(rotation_z_to(&f(&[0])), Err(Error::Shape { .. })));
        // Empty batches are fine.
        let empty = densify(&f(&[0, 5, 3]), &f(&[0, 5, 3]), &f(&[0, 5]), &cfg).map(|t| t.size());
        assert_eq!(empty.ok(), Some(vec![0, 80, 3]));
    }
}

//! Warm starts into a wider network: a trained network's weights embedded in one whose hidden
//! layers have more units, computing the same function, so capacity can grow without
//! throwing away the hours a model has trained.
//!
//! Why: the shipped `cpu` model fits its own training objects barely better than unseen ones
//! (CD-L1 ×1e3 29.55 on the 2,430 training objects, 31.11 on validation; MODEL_CARD): it
//! underfits, and a wider network trained from scratch would need the same CPU hours again
//! to catch up.
//!
//! Each variable of the wider network takes the old one as its leading block. For a Linear
//! weight `W [out, in]` the block `W[..out₀, in₀..]` — the old units' weights from the new
//! units of the layer before — is zeroed, so the new units cannot change what the old ones
//! compute; the new units' own weights (rows `out₀..`) and biases keep the wider network's
//! fresh initialisation. The new units start with nothing downstream of them and their
//! outgoing weights get gradients from the first step on (Net2Net's idea, Chen et al. 2016,
//! with zeroed outgoing weights instead of split units).
//!
//! This preserves the function only when the grown units are the last inputs of every layer
//! they feed (hidden widths inside one MLP, the latent); a width that feeds an attention
//! vector or the front of a concatenation (the GAT width, the GCN width) moves the columns
//! after it. Rather than encode which widths may grow, [`widen_into`]
//! checks the result: both networks complete a fixed cloud, and a difference beyond float
//! rounding is an error naming the largest one.

use std::collections::BTreeMap;

use tch::{nn, Device, Kind, Tensor};

use super::{Gascn, ModelConfig};
use crate::error::{Error, Result};

/// Largest difference (normalised frame: the input's half-diagonal is 1) between the two
/// networks' outputs on the check cloud that still counts as the same function. The extra
/// zero terms change libtorch's summation order, which moves results by ~1e-6.
pub const PRESERVE_TOLERANCE: f64 = 1e-4;

/// Copies `src`'s weights into the wider `dst` (see the [module docs](self)) and checks that
/// `dst` computes what `src` does. Returns the largest output difference found.
///
/// # Errors
/// [`Error::InvalidArgument`] when a variable of `dst` has no counterpart in `src`, shrinks,
/// changes rank, or when the widened network computes another function (a width that cannot
/// grow this way changed); [`Error::Torch`].
pub fn widen_into(
    src_vs: &nn::VarStore,
    src: &Gascn,
    dst_vs: &nn::VarStore,
    dst: &Gascn,
) -> Result<f64> {
    let from: BTreeMap<String, Tensor> = src_vs.variables().into_iter().collect();
    let to = dst_vs.variables();
    if let Some(name) = from.keys().find(|k| !to.contains_key(*k)) {
        return Err(Error::invalid(
            "init",
            format!("{name} of the checkpoint has no place in the wider network"),
        ));
    }
    tch::no_grad(|| -> Result<()> {
        for (name, t) in &to {
            let s = from.get(name).ok_or_else(|| {
                Error::invalid("init", format!("{name} is not in the checkpoint"))
            })?;
            let (ss, ds) = (s.size(), t.size());
            if ss.len() != ds.len() || ss.iter().zip(&ds).any(|(a, b)| a > b) {
                return Err(Error::invalid(
                    "init",
                    format!("{name}: {ss:?} in the checkpoint, {ds:?} here: widths can only grow"),
                ));
            }
            let s = s.f_to_device(t.device())?;
            match ds.len() {
                1 => t.f_narrow(0, 0, ss[0])?.f_copy_(&s)?,
                2 => {
                    let old_rows = t.f_narrow(0, 0, ss[0])?;
                    old_rows.f_narrow(1, 0, ss[1])?.f_copy_(&s)?;
                    if ds[1] > ss[1] {
                        let _ = old_rows.f_narrow(1, ss[1], ds[1] - ss[1])?.f_zero_()?;
                    }
                }
                _ if ss == ds => t.shallow_clone().f_copy_(&s)?,
                _ => {
                    return Err(Error::invalid(
                        "init",
                        format!("{name}: only vectors and matrices can grow, not {ds:?}"),
                    ))
                }
            }
        }
        Ok(())
    })?;
    let diff = output_difference(src, dst, src_vs.device())?;
    if diff.is_nan() || diff > PRESERVE_TOLERANCE {
        return Err(Error::invalid(
            "init",
            format!(
                "the widened network computes another function (outputs differ by up to \
                 {diff:.3e}): a width can grow when its units are the last inputs of the \
                 layers they feed (coarse_fc, fuse_hidden, latent, phi_sigma_hidden, \
                 refine_hidden, every width but the last of cart_mlp, c_map, g_map, phi1), \
                 not when they feed an attention vector or the front of a concatenation \
                 (gat_dim, gcn_dim, the last width of cart_mlp, c_map, phi1)"
            ),
        ));
    }
    Ok(diff)
}

/// The wider network of `dst_cfg`, freshly initialised from `init`, with the already loaded
/// checkpoint `src` (read from `checkpoint`, which names it in errors) embedded (see
/// [`widen_into`]), on `src_vs`'s device.
///
/// # Errors
/// As [`widen_into`], the problem prefixed with the checkpoint's path.
pub fn widened(
    src_vs: &nn::VarStore,
    src: &Gascn,
    checkpoint: &std::path::Path,
    dst_cfg: &ModelConfig,
    init: super::WeightInit,
) -> Result<(nn::VarStore, Gascn)> {
    let vs = nn::VarStore::new(src_vs.device());
    let model = Gascn::new(&vs.root(), dst_cfg, init)?;
    widen_into(src_vs, src, &vs, &model).map_err(|e| match e {
        Error::InvalidArgument { name, problem } => Error::InvalidArgument {
            name,
            problem: format!("{}: {problem}", checkpoint.display()),
        },
        e => e,
    })?;
    Ok((vs, model))
}

/// Largest absolute difference of coarse, fine and σ outputs of two networks on a fixed
/// cloud: 2,048 points of an ellipsoid with a bump, in the normalised frame.
fn output_difference(a: &Gascn, b: &Gascn, device: Device) -> Result<f64> {
    let n = 2048usize;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut flat = Vec::with_capacity(3 * n);
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - z * z).sqrt();
        let t = golden * i as f64;
        let bump = 1.0 + 0.3 * (3.0 * t).sin() * r;
        flat.extend([
            (0.5 * r * t.cos() * bump) as f32,
            (0.35 * r * t.sin() * bump) as f32,
            (0.6 * z) as f32,
        ]);
    }
    let x = Tensor::f_from_slice(&flat)?
        .f_view([1, n as i64, 3])?
        .f_to(device)?;
    let (oa, ob) =
        tch::no_grad(|| -> Result<_> { Ok((a.forward(&x, None)?, b.forward(&x, None)?)) })?;
    let mut worst = 0.0f64;
    let mut pairs = vec![(&oa.coarse, &ob.coarse), (&oa.fine, &ob.fine)];
    if let (Some(sa), Some(sb)) = (&oa.sigma, &ob.sigma) {
        pairs.push((sa, sb));
    }
    for (p, q) in pairs {
        let d = p
            .f_to_kind(Kind::Double)?
            .f_sub(&q.f_to_kind(Kind::Double)?)?
            .f_abs()?
            .f_max()?;
        let d = f64::try_from(&d)?;
        worst = if d.is_nan() { f64::NAN } else { worst.max(d) };
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WeightInit;

    fn build(cfg: &ModelConfig, seed: u64) -> (nn::VarStore, Gascn) {
        let vs = nn::VarStore::new(Device::Cpu);
        let m = Gascn::new(&vs.root(), cfg, WeightInit::new(seed)).unwrap();
        (vs, m)
    }

    #[test]
    fn hidden_widths_grow_without_changing_the_outputs() {
        let small = ModelConfig::tiny();
        let mut wide = small.clone();
        wide.coarse_fc = vec![96, 80];
        wide.fuse_hidden = vec![128];
        wide.phi1 = vec![48, small.phi1[1]];
        wide.phi_sigma_hidden = vec![48, 24];
        wide.refine_hidden = small.refine_hidden.iter().map(|w| w + 8).collect();
        let (svs, s) = build(&small, 1);
        let (dvs, d) = build(&wide, 2);
        let before = output_difference(&s, &d, Device::Cpu).unwrap();
        assert!(before > 1e-2, "two random networks should differ: {before}");
        let diff = widen_into(&svs, &s, &dvs, &d).unwrap();
        assert!(diff <= PRESERVE_TOLERANCE, "{diff}");
        assert!(crate::model::parameter_count(&dvs) > crate::model::parameter_count(&svs));
        // The new units are live: their incoming weights are not all zero, and the zeroed
        // block is exactly the old units' weights from the new ones.
        let w = dvs.variables()["decoder.coarse.1.weight"].shallow_clone();
        let old = w.narrow(0, 0, small.coarse_fc[1]);
        let zeroed = old.narrow(1, small.coarse_fc[0], 96 - small.coarse_fc[0]);
        assert_eq!(f64::try_from(zeroed.abs().max()).unwrap(), 0.0);
        let fresh = w.narrow(0, small.coarse_fc[1], 80 - small.coarse_fc[1]);
        assert!(f64::try_from(fresh.abs().max()).unwrap() > 0.0);
        // Equal configurations are a plain copy.
        let (cvs, c) = build(&small, 3);
        assert_eq!(widen_into(&svs, &s, &cvs, &c).unwrap(), 0.0);
    }

    #[test]
    fn widths_that_move_columns_or_shrink_are_refused() {
        let small = ModelConfig::tiny();
        let (svs, s) = build(&small, 1);
        // The GAT width feeds the attention vector and a concatenation.
        let mut gat = small.clone();
        gat.gat_dim += 8;
        let (gvs, g) = build(&gat, 2);
        let err = widen_into(&svs, &s, &gvs, &g).unwrap_err().to_string();
        assert!(err.contains("another function"), "{err}");
        // A narrower network is not a widening.
        let mut narrow = small.clone();
        narrow.coarse_fc = vec![32, 32];
        let (nvs, n) = build(&narrow, 2);
        let err = widen_into(&svs, &s, &nvs, &n).unwrap_err().to_string();
        assert!(err.contains("can only grow"), "{err}");
        // Another structure (one more layer) has variables the checkpoint lacks.
        let mut deeper = small.clone();
        deeper.coarse_fc = vec![64, 64, 64];
        let (dvs, d) = build(&deeper, 2);
        let err = widen_into(&svs, &s, &dvs, &d).unwrap_err().to_string();
        assert!(
            err.contains("not in the checkpoint") || err.contains("can only grow"),
            "{err}"
        );
    }
}

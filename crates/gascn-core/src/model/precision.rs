//! Mixed precision: the Linear layers' matrix products in bf16, everything else in fp32.
//!
//! libtorch's CPU autocast is not reachable through `tch` (its `autocast` toggles the CUDA
//! one only), so the network does the same thing explicitly: inside a
//! [`Precision::Bf16`] scope every Linear layer casts its input and weights to bf16 (on this
//! project's CPUs oneDNN runs them on AMX tiles), runs its LeakyReLU chain in bf16, and hands
//! an fp32 tensor back at the end of each MLP. Attention softmax, normalisation of the
//! normals, σ, the grid's rotation and the loss stay in fp32, and the weights themselves (and
//! Adam's moments) are always fp32: the casts are differentiable, so gradients reach the fp32
//! master weights.
//!
//! The scope is thread-local, like PyTorch's autocast: [`crate::model::Gascn::forward`] enters
//! its configured precision for the duration of the call.

use serde::{Deserialize, Serialize};
use std::cell::Cell;
use std::fmt;
use std::str::FromStr;
use tch::{Kind, Tensor};

use crate::error::{Error, Result};

/// The arithmetic of the network's matrix products.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Everything in fp32.
    #[default]
    Fp32,
    /// Linear layers in bf16 with fp32 weights, inputs to sensitive ops and outputs in fp32.
    Bf16,
}

thread_local! {
    static CURRENT: Cell<Precision> = const { Cell::new(Precision::Fp32) };
}

impl Precision {
    /// The precision in force on this thread.
    #[must_use]
    pub fn current() -> Precision {
        CURRENT.with(Cell::get)
    }

    /// Runs `f` with `self` in force on this thread, restoring the previous one afterwards
    /// (also when `f` panics).
    pub fn scope<T>(self, f: impl FnOnce() -> T) -> T {
        struct Restore(Precision);
        impl Drop for Restore {
            fn drop(&mut self) {
                CURRENT.with(|c| c.set(self.0));
            }
        }
        let _restore = Restore(CURRENT.with(|c| c.replace(self)));
        f()
    }

    /// The tensor kind of the matrix products.
    #[must_use]
    pub fn kind(self) -> Kind {
        match self {
            Precision::Fp32 => Kind::Float,
            Precision::Bf16 => Kind::BFloat16,
        }
    }

    /// `auto` on the command line: [`Precision::Bf16`] where this CPU runs bf16 products
    /// natively ([`cpu_has_native_bf16`]), [`Precision::Fp32`] elsewhere. It looks at the CPU
    /// only: on a GPU, name the precision.
    #[must_use]
    pub fn auto() -> Precision {
        if cpu_has_native_bf16() {
            Precision::Bf16
        } else {
            Precision::Fp32
        }
    }

    /// The name used on the command line and in configs: `fp32` or `bf16`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Precision {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "fp32" | "float32" | "f32" => Ok(Precision::Fp32),
            "bf16" | "bfloat16" => Ok(Precision::Bf16),
            "auto" => Ok(Precision::auto()),
            other => Err(Error::invalid(
                "precision",
                format!("unknown precision {other:?} (expected fp32, bf16 or auto)"),
            )),
        }
    }
}

/// Whether this CPU has bf16 matrix arithmetic in hardware: AVX512-BF16 on x86-64 (every CPU
/// with AMX-BF16 has it too), the BF16 extension on aarch64.
///
/// Without it oneDNN emulates bf16 and [`Precision::Bf16`] is far slower than fp32, not faster:
/// the `cpu` preset trained at 1.2 samples/s in bf16 against 15.5 in fp32 on a 2-core AMD EPYC
/// with AVX2 only (2026-12-22), where the project's Xeon with AMX gains 1.27× from bf16.
#[must_use]
pub fn cpu_has_native_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(target_arch = "aarch64")]
    {
        std::arch::is_aarch64_feature_detected!("bf16")
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        false
    }
}

/// Casts `x` to `kind` unless it already is.
pub(crate) fn to_kind(x: &Tensor, kind: Kind) -> Result<Tensor> {
    if x.kind() == kind {
        Ok(x.shallow_clone())
    } else {
        Ok(x.f_to_kind(kind)?)
    }
}

/// Replaces a module's Linear weights (and biases) by copies of kind `kind`, for inference.
///
/// Inside a [`Precision::Bf16`] scope every Linear layer casts its fp32 weights to bf16 on
/// every call; for the `paper` preset that is 9.6M values, ~6 ms of a ~36 ms completion on 2
/// cores. A [`crate::complete::Completer`] never trains, so it casts once at load. The
/// module's `VarStore` keeps the fp32 variables; the module no longer reads them, so a
/// module cast this way must not be trained or saved.
pub(crate) trait CastWeights {
    /// Casts every Linear weight and bias of `self` to `kind`.
    fn cast_weights(&mut self, kind: Kind) -> Result<()>;
}

impl CastWeights for tch::nn::Linear {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        self.ws = to_kind(&self.ws, kind)?;
        if let Some(b) = &self.bs {
            self.bs = Some(to_kind(b, kind)?);
        }
        Ok(())
    }
}

/// `x · wsᵀ + bs` in the current precision; the result has the current precision's kind.
pub(crate) fn linear(x: &Tensor, ws: &Tensor, bs: Option<&Tensor>) -> Result<Tensor> {
    let kind = Precision::current().kind();
    let x = to_kind(x, kind)?;
    let ws = to_kind(ws, kind)?;
    let bs = bs.map(|b| to_kind(b, kind)).transpose()?;
    Ok(x.f_linear(&ws, bs.as_ref())?)
}

/// `x · w` in the current precision, returned in fp32.
pub(crate) fn matmul_f32(x: &Tensor, w: &Tensor) -> Result<Tensor> {
    let kind = Precision::current().kind();
    let y = to_kind(x, kind)?.f_matmul(&to_kind(w, kind)?)?;
    to_kind(&y, Kind::Float)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::init::test_tensor;

    #[test]
    fn scope_sets_and_restores() {
        assert_eq!(Precision::current(), Precision::Fp32);
        let inner = Precision::Bf16.scope(|| {
            let nested = Precision::Fp32.scope(Precision::current);
            (Precision::current(), nested)
        });
        assert_eq!(inner, (Precision::Bf16, Precision::Fp32));
        assert_eq!(Precision::current(), Precision::Fp32);
    }

    #[test]
    fn parses_names() {
        assert_eq!("bf16".parse::<Precision>().unwrap(), Precision::Bf16);
        assert_eq!("FP32".parse::<Precision>().unwrap(), Precision::Fp32);
        // `auto` follows the CPU, whatever it is.
        let auto = "auto".parse::<Precision>().unwrap();
        assert_eq!(auto == Precision::Bf16, cpu_has_native_bf16());
        assert!("fp16".parse::<Precision>().is_err());
    }

    #[test]
    fn bf16_linear_is_close_and_differentiable() {
        let x = test_tensor(&[64, 32], 1, true).to_kind(Kind::Float);
        let w = test_tensor(&[16, 32], 2, true)
            .to_kind(Kind::Float)
            .set_requires_grad(true);
        let exact = linear(&x, &w, None).unwrap();
        let approx = Precision::Bf16.scope(|| linear(&x, &w, None).unwrap());
        assert_eq!(approx.kind(), Kind::BFloat16);
        let rel = (approx.to_kind(Kind::Float) - &exact)
            .abs()
            .max()
            .double_value(&[])
            / exact.abs().max().double_value(&[]);
        assert!(rel < 2e-2, "relative error {rel}");
        approx.to_kind(Kind::Float).sum(Kind::Float).backward();
        let g = w.grad();
        assert_eq!(
            g.kind(),
            Kind::Float,
            "the master weight's gradient stays fp32"
        );
        assert!(g.abs().sum(Kind::Float).double_value(&[]) > 0.0);
    }
}

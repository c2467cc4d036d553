//! The libtorch calls that tch does not bind, through the C++ shim `csrc/shim.cpp` (compiled by
//! `build.rs` against libtorch's headers). Written by hand because no crate binds them: tch's
//! `leaky_relu` fixes its slope at 0.01, and it has no fused optimiser kernels.

use crate::error::Result;
use std::ffi::{c_char, c_int, c_void, CStr};
use tch::{TchError, Tensor};

extern "C" {
    fn gascn_leaky_relu(
        x: *const c_void,
        negative_slope: f64,
        error: *mut *mut c_char,
    ) -> *mut c_void;
    #[allow(clippy::too_many_arguments)] // the kernel's own argument list
    fn gascn_fused_adam(
        params: *const *mut c_void,
        grads: *const *mut c_void,
        exp_avgs: *const *mut c_void,
        exp_avg_sqs: *const *mut c_void,
        n: usize,
        step: f64,
        lr: f64,
        beta1: f64,
        beta2: f64,
        eps: f64,
        error: *mut *mut c_char,
    ) -> c_int;
    fn gascn_free_error(error: *mut c_char);
}

/// The shim's error message as a [`TchError::Torch`], freeing it.
///
/// # Safety
/// `error` is null or a message from the shim that nothing else frees.
unsafe fn take_error(error: *mut c_char, what: &str) -> crate::Error {
    let message = if error.is_null() {
        format!("{what} failed")
    } else {
        // SAFETY: a NUL-terminated string from `strdup`, freed once, here.
        unsafe {
            let m = CStr::from_ptr(error).to_string_lossy().into_owned();
            gascn_free_error(error);
            m
        }
    };
    TchError::Torch(message).into()
}

/// `at::leaky_relu(x, negative_slope)`, differentiable (see [`crate::model::mlp::leaky_relu`]).
pub(crate) fn leaky_relu(x: &Tensor, negative_slope: f64) -> Result<Tensor> {
    let mut error: *mut c_char = std::ptr::null_mut();
    // SAFETY: `x.as_ptr()` is a live `at::Tensor*` for the call (tch's handle type); the shim
    // returns either a new heap `at::Tensor*`, which `Tensor::from_ptr` takes ownership of (tch
    // frees it with `delete` on drop, as for its own results), or null with `error` set.
    unsafe {
        let out = gascn_leaky_relu(x.as_ptr().cast(), negative_slope, &mut error);
        if out.is_null() {
            return Err(take_error(error, "leaky_relu"));
        }
        Ok(Tensor::from_ptr(out.cast()))
    }
}

/// tch's handles (`at::Tensor*`) of `tensors`, for a call that only borrows them.
fn handles<'t>(tensors: impl IntoIterator<Item = &'t Tensor>) -> Vec<*mut c_void> {
    tensors
        .into_iter()
        .map(|t| t.as_ptr().cast_mut().cast())
        .collect()
}

/// One Adam update in place by libtorch's fused CPU kernel (`at::_fused_adam_`): for each
/// `(param, grad, exp_avg, exp_avg_sq)`, all four the same shape and fp32, `step` the number of
/// this update (≥ 1). No weight decay, no AMSGrad.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fused_adam(
    params: &[&Tensor],
    grads: &[Tensor],
    exp_avgs: &[&Tensor],
    exp_avg_sqs: &[&Tensor],
    step: u64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
) -> Result<()> {
    let n = params.len();
    assert!(grads.len() == n && exp_avgs.len() == n && exp_avg_sqs.len() == n);
    if n == 0 {
        return Ok(());
    }
    let (p, g) = (handles(params.iter().copied()), handles(grads));
    let (m, v) = (
        handles(exp_avgs.iter().copied()),
        handles(exp_avg_sqs.iter().copied()),
    );
    let mut error: *mut c_char = std::ptr::null_mut();
    // SAFETY: four arrays of `n` live `at::Tensor*` handles for the call; the kernel updates
    // the tensors they point to in place and keeps none of them.
    unsafe {
        let rc = gascn_fused_adam(
            p.as_ptr(),
            g.as_ptr(),
            m.as_ptr(),
            v.as_ptr(),
            n,
            step as f64,
            lr,
            beta1,
            beta2,
            eps,
            &mut error,
        );
        if rc != 0 {
            return Err(take_error(error, "_fused_adam_"));
        }
    }
    Ok(())
}

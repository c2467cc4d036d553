// The libtorch calls that tch does not bind (or binds without the arguments we need), called
// through the dispatcher like tch's own wrapper, so autograd records them as any libtorch op.
// The Rust side is `src/shim.rs`.
//
// Tensor handles are tch's: a heap-allocated `at::Tensor` that the Rust side owns and frees.
// Every function catches C++ exceptions and reports them through `*error`, a `strdup`ed message
// the caller frees with `gascn_free_error`.
#include <ATen/core/Tensor.h>
#include <ATen/ops/_fused_adam.h>
#include <ATen/ops/leaky_relu.h>
#include <ATen/ops/scalar_tensor.h>

#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <vector>

namespace {

void report(char** error, const char* message) { *error = strdup(message); }

std::vector<at::Tensor> tensors(void* const* handles, size_t n) {
    std::vector<at::Tensor> out;
    out.reserve(n);
    for (size_t i = 0; i < n; ++i) {
        out.push_back(*static_cast<const at::Tensor*>(handles[i]));  // shares the storage
    }
    return out;
}

}  // namespace

extern "C" {

// `leaky_relu(x, negative_slope)`: tch binds it with the slope fixed at 0.01. Returns a new
// tensor handle, or null with `*error` set.
void* gascn_leaky_relu(const void* x, double negative_slope, char** error) {
    try {
        const at::Tensor& input = *static_cast<const at::Tensor*>(x);
        return new at::Tensor(at::leaky_relu(input, negative_slope));
    } catch (const std::exception& e) {
        report(error, e.what());
    } catch (...) {
        report(error, "unknown C++ exception in leaky_relu");
    }
    return nullptr;
}

// One Adam update of `n` parameters in place by libtorch's fused CPU kernel (one pass over each
// parameter, its gradient and its two moments), `step` the number of this update (≥ 1).
// Returns 0, or -1 with `*error` set.
int gascn_fused_adam(void* const* params, void* const* grads, void* const* exp_avgs,
                     void* const* exp_avg_sqs, size_t n, double step, double lr, double beta1,
                     double beta2, double eps, char** error) {
    if (n == 0) {
        return 0;
    }
    try {
        auto p = tensors(params, n), g = tensors(grads, n), m = tensors(exp_avgs, n),
             v = tensors(exp_avg_sqs, n);
        // The kernel reads each parameter's step count from a tensor (PyTorch's optimiser
        // increments them before the call); one read-only tensor serves them all, on the
        // parameters' device (the CUDA kernel reads it there, the CPU one on the host).
        auto options = at::TensorOptions().dtype(at::kFloat).device(p[0].device());
        std::vector<at::Tensor> steps(n, at::scalar_tensor(step, options));
        at::_fused_adam_(p, g, m, v, /*max_exp_avg_sqs=*/{}, steps, lr, beta1, beta2,
                         /*weight_decay=*/0.0, eps, /*amsgrad=*/false, /*maximize=*/false);
        return 0;
    } catch (const std::exception& e) {
        report(error, e.what());
    } catch (...) {
        report(error, "unknown C++ exception in _fused_adam_");
    }
    return -1;
}

void gascn_free_error(char* error) { std::free(error); }

}  // extern "C"

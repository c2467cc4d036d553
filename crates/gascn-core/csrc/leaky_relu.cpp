// libtorch's own `leaky_relu(x, negative_slope)`, which tch does not expose with a slope (its
// binding fixes 0.01). Called through the dispatcher, so autograd records it and its backward is
// libtorch's vectorised `leaky_relu_backward`: no weight gradient to reduce, unlike the PReLU
// that stood in for it (see `model::mlp::leaky_relu`).
//
// The tensor handles are tch's: a heap-allocated `at::Tensor` that the Rust side owns and frees.
#include <ATen/core/Tensor.h>
#include <ATen/ops/leaky_relu.h>

#include <cstdlib>
#include <cstring>
#include <exception>

extern "C" {

// Returns a new tensor handle, or null with `*error` set to a message the caller frees with
// `gascn_free_error`.
void* gascn_leaky_relu(const void* x, double negative_slope, char** error) {
    try {
        const at::Tensor& input = *static_cast<const at::Tensor*>(x);
        return new at::Tensor(at::leaky_relu(input, negative_slope));
    } catch (const std::exception& e) {
        *error = strdup(e.what());
    } catch (...) {
        *error = strdup("unknown C++ exception in leaky_relu");
    }
    return nullptr;
}

void gascn_free_error(char* error) { std::free(error); }

}  // extern "C"

//! Data parallelism inside one CPU training step: the batch split into shards, each shard's
//! forward, loss and backward on its own thread, the gradients summed in shard order.
//!
//! Why: libtorch parallelises each op over its intra-op threads, and on a small network most
//! ops are too short to keep two cores busy (the elementwise passes, the small GEMMs, the
//! autograd bookkeeping between them). Two 1-thread training processes side by side made
//! 3.3–3.6 steps/s each on the 2-vCPU machine where one 2-thread process made ~5.9 (session 17).
//! Shards give one process the same shape of work: each shard runs on one libtorch thread,
//! and the shards overlap where the ops cannot.
//!
//! The result is the full batch's gradient: every cloud's loss is independent of the others
//! (the network has no batch statistics), the loss is the batch mean, so shard `s` with `n_s`
//! of the `B` clouds contributes `n_s / B` × its own mean. Only the order of the floating-point
//! sums differs from the unsharded step, and it is fixed (shard 0's gradient, then shard 1's,
//! …), so a run is reproducible whatever the threads' timing.

use crate::error::{Error, Result};
use crate::model::{Gascn, Output};
use tch::{Device, Tensor};

/// How many shards a step of `batch` clouds on `device` uses with `threads` libtorch threads:
/// one per thread, at most one per cloud; 1 (no sharding) on CUDA or with one thread.
#[must_use]
pub fn shard_count(batch: usize, threads: usize, device: Device) -> usize {
    if device != Device::Cpu {
        return 1;
    }
    threads.min(batch).max(1)
}

/// The clouds of each shard: `[start, len)` ranges that cover `0..batch` in order, sizes
/// differing by at most one.
#[must_use]
pub fn shard_ranges(batch: usize, shards: usize) -> Vec<(usize, usize)> {
    let shards = shards.clamp(1, batch.max(1));
    let (base, extra) = (batch / shards, batch % shards);
    let mut start = 0;
    (0..shards)
        .map(|s| {
            let len = base + usize::from(s < extra);
            let range = (start, len);
            start += len;
            range
        })
        .collect()
}

/// `&T` sent to the shard threads.
///
/// `tch::Tensor` is `Send` but not `Sync`, so Rust cannot see that a network and the batch
/// may be read from two threads at once. libtorch allows it: a forward and a `narrow` only
/// read their tensors (the refcounts are atomic), and autograd takes a lock where two graphs
/// meet at the same leaf (its gradient accumulator). Nothing in [`Gascn::forward`] writes to
/// the network (its precision scope is thread-local), and one thread at a time writes the
/// `.grad()`s: shard 0's backward while the shards run, the calling thread's sums after.
struct SharedRef<'a, T: ?Sized>(&'a T);
// SAFETY: see the type's comment; what is shared is only read while the threads run.
unsafe impl<T: ?Sized> Send for SharedRef<'_, T> {}
// SAFETY: as above.
unsafe impl<T: ?Sized> Sync for SharedRef<'_, T> {}

impl<'a, T: ?Sized> SharedRef<'a, T> {
    /// The reference (a method, so that a closure captures the whole wrapper, not its field).
    fn get(&self) -> &'a T {
        self.0
    }
}

/// One training step's forward and backward over `shards` shards of the batch.
///
/// `loss(output, gt)` returns a shard's scalar loss (the mean over its clouds) and whatever
/// the caller wants back from it (its parts, as `f64`s). On return each of `params` holds the
/// full batch's gradient in `.grad()` (zeroed first, as before any backward), and the list
/// holds each shard's `(weight n_s / B, extra)` in shard order.
///
/// The shards run on rayon's pool. Its threads persist; with a thread spawned per step instead,
/// the spawned thread's shard took 200–220 ms against the calling thread's 160–180 (the
/// bundled `cpu` network, bf16, 4 clouds each), on rayon's threads both take 170–190. Shard 0 accumulates into
/// `.grad()` as a plain backward does; the others hand their gradients back (`run_backward`),
/// which the calling thread then adds in shard order, so no two threads ever write the same
/// gradient. While the shards run, libtorch's intra-op threads are `threads / shards` (at
/// least 1) on every thread involved, restored on the calling thread afterwards, so the shards
/// do not oversubscribe the cores. With one shard this is the plain step on the calling thread.
///
/// # Shapes
/// `input [B, N, 3]`, `gt [B, M, 3]`.
///
/// # Errors
/// [`Error::Shape`] when `input` and `gt` differ in batch size; the model's, the loss's and
/// libtorch's errors of any shard (the first in shard order).
pub fn forward_backward<T, F>(
    model: &Gascn,
    params: &[&Tensor],
    input: &Tensor,
    gt: &Tensor,
    shards: usize,
    loss: F,
) -> Result<Vec<(f64, T)>>
where
    T: Send,
    F: Fn(&Output, &Tensor) -> Result<(Tensor, T)> + Sync,
{
    let batch = input.size().first().copied().unwrap_or(0);
    if gt.size().first().copied() != Some(batch) {
        return Err(Error::Shape {
            name: "ground truth",
            expected: format!("[{batch}, M, 3]"),
            got: format!("{:?}", gt.size()),
        });
    }
    let b = usize::try_from(batch).unwrap_or(0);
    let ranges = shard_ranges(b, shards);
    let weight = |len: usize| len as f64 / b.max(1) as f64;
    for p in params {
        let mut g = p.grad();
        if g.defined() {
            let _ = g.f_detach_()?.f_zero_()?;
        }
    }
    let shards_run = ranges.len() > 1;
    let restore = tch::get_num_threads();
    let per_shard = (restore / ranges.len() as i32).max(1);
    // `inputs` None: accumulate into `.grad()`; Some: return the gradients of those tensors.
    let one =
        |(start, len): (usize, usize), inputs: Option<&[Tensor]>| -> Result<(Vec<Tensor>, T)> {
            let (s, l) = (start as i64, len as i64);
            if shards_run {
                // This thread's own OpenMP team size: a rayon thread keeps the size it first saw.
                tch::set_num_threads(per_shard);
            }
            let out = model.forward(&input.f_narrow(0, s, l)?, None)?;
            let (total, extra) = loss(&out, &gt.f_narrow(0, s, l)?)?;
            let scaled = total.f_mul_scalar(weight(len))?;
            let grads = match inputs {
                None => {
                    scaled.f_backward()?;
                    Vec::new()
                }
                Some(inputs) => Tensor::f_run_backward(&[scaled], inputs, false, false)?,
            };
            Ok((grads, extra))
        };
    if ranges.len() == 1 {
        let (_, extra) = one(ranges[0], None)?;
        return Ok(vec![(1.0, extra)]);
    }
    tch::set_num_threads(per_shard);
    let handles: Vec<Tensor> = params.iter().map(|p| p.shallow_clone()).collect();
    let (shared, inputs) = (SharedRef(&one), SharedRef(handles.as_slice()));
    let results: Vec<Result<(Vec<Tensor>, T)>> = {
        use rayon::prelude::*;
        ranges
            .par_iter()
            .enumerate()
            .map(|(i, &range)| shared.get()(range, (i > 0).then_some(inputs.get())))
            .collect()
    };
    tch::set_num_threads(restore);
    let mut extras = Vec::with_capacity(results.len());
    for (s, (result, &(_, len))) in results.into_iter().zip(&ranges).enumerate() {
        let (grads, extra) = result?;
        extras.push((weight(len), extra));
        if s == 0 {
            continue;
        }
        for (p, g) in params.iter().zip(&grads) {
            let mut acc = p.grad();
            match (acc.defined(), g.defined()) {
                (true, true) => {
                    let _ = acc.f_add_(g)?;
                }
                (false, true) => {
                    return Err(Error::invalid(
                        "training step",
                        "a parameter has a gradient in one shard and none in the first",
                    ))
                }
                _ => {}
            }
        }
    }
    Ok(extras)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chamfer::tensor::completion_loss;
    use crate::model::{init, ModelConfig, WeightInit};
    use tch::{nn::VarStore, Kind};

    #[test]
    fn ranges_cover_the_batch_in_order_and_balanced() {
        assert_eq!(shard_ranges(8, 2), vec![(0, 4), (4, 4)]);
        assert_eq!(shard_ranges(8, 3), vec![(0, 3), (3, 3), (6, 2)]);
        assert_eq!(shard_ranges(3, 8), vec![(0, 1), (1, 1), (2, 1)]);
        assert_eq!(shard_ranges(5, 1), vec![(0, 5)]);
        assert_eq!(shard_ranges(0, 2), vec![(0, 0)]);
        assert_eq!(shard_count(8, 2, Device::Cpu), 2);
        assert_eq!(shard_count(1, 2, Device::Cpu), 1);
        assert_eq!(shard_count(8, 16, Device::Cpu), 8);
        assert_eq!(shard_count(8, 0, Device::Cpu), 1);
        assert_eq!(shard_count(8, 2, Device::Cuda(0)), 1);
    }

    /// Every parameter's gradient and the loss, after one `forward_backward` of `shards`.
    fn gradients(shards: usize) -> (Vec<Tensor>, f64) {
        let vs = VarStore::new(Device::Cpu);
        let model = Gascn::new(&vs.root(), &ModelConfig::tiny(), WeightInit::new(3)).unwrap();
        let input = init::test_tensor(&[5, 96, 3], 11, false).to_kind(Kind::Float) - 0.5;
        let gt = init::test_tensor(&[5, 200, 3], 12, false).to_kind(Kind::Float) - 0.5;
        let params = vs.trainable_variables();
        let refs: Vec<&Tensor> = params.iter().collect();
        // Twice: the second call must overwrite the first call's gradients, not add to them.
        let mut parts = Vec::new();
        for _ in 0..2 {
            parts = forward_backward(&model, &refs, &input, &gt, shards, |out, gt| {
                let loss = completion_loss(&out.coarse, &out.fine, gt, 1.0)?;
                let value = loss.f_double_value(&[])?;
                Ok((loss, value))
            })
            .unwrap();
        }
        assert_eq!(parts.len(), shards.min(5));
        let weights: f64 = parts.iter().map(|(w, _)| w).sum();
        assert!((weights - 1.0).abs() < 1e-12);
        let loss = parts.iter().map(|(w, l)| w * l).sum();
        (params.iter().map(|p| p.grad().copy()).collect(), loss)
    }

    #[test]
    fn shards_give_the_full_batch_gradient() {
        let (whole, loss) = gradients(1);
        assert!(whole.iter().all(Tensor::defined));
        for shards in [2, 3, 5] {
            let (sharded, sharded_loss) = gradients(shards);
            assert!(
                (sharded_loss - loss).abs() <= 1e-6 * loss.abs(),
                "{shards} shards"
            );
            for (a, b) in whole.iter().zip(&sharded) {
                let scale = a.abs().max().double_value(&[]).max(1e-12);
                let diff = (a - b).abs().max().double_value(&[]);
                assert!(diff <= 1e-4 * scale, "{shards} shards: {diff} of {scale}");
            }
        }
    }

    #[test]
    fn sharded_gradients_are_reproducible_bit_for_bit() {
        let (a, _) = gradients(2);
        let (b, _) = gradients(2);
        for (x, y) in a.iter().zip(&b) {
            assert!(x.equal(y));
        }
    }

    #[test]
    fn mismatched_batches_are_refused() {
        let vs = VarStore::new(Device::Cpu);
        let model = Gascn::new(&vs.root(), &ModelConfig::tiny(), WeightInit::new(3)).unwrap();
        let input = Tensor::zeros([2, 96, 3], (Kind::Float, Device::Cpu));
        let gt = Tensor::zeros([3, 96, 3], (Kind::Float, Device::Cpu));
        let err = forward_backward(&model, &[], &input, &gt, 2, |out, _| {
            Ok((out.fine.sum(Kind::Float), ()))
        })
        .unwrap_err();
        assert!(matches!(err, Error::Shape { .. }), "{err}");
    }
}

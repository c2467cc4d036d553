//! Heap settings for libtorch's CPU tensors.
//!
//! libtorch allocates every CPU tensor with `malloc`, and a training step or a completion at
//! 16,384 points makes dozens of temporaries of 10–40 MB (`[8, 16384, 64]` floats is 33.5 MB).
//! glibc serves blocks above its mmap threshold (dynamic, at most 32 MB) with a fresh `mmap`
//! and returns them with `munmap`, and trims the heap top above 128 kB: every such
//! temporary then costs its size in page faults and zeroed pages, again on every step. On
//! the 2-core machines this project trains on that was a third of the backward pass
//! (`examples/profile_step.rs`: backward 341 → 226 ms per step of the `cpu` preset, page
//! faults 1.35 M → 0.5 M for 4 steps).
//!
//! [`reuse_freed_memory`] raises both thresholds once per process, so freed blocks stay in the
//! heap and the next step reuses them. The process's peak memory is unchanged (the same
//! tensors are alive at the peak); what changes is that it keeps up to [`TRIM_THRESHOLD`]
//! bytes of free heap instead of handing it back. The trainer and [`crate::Completer`] call
//! it on the CPU; other glibc programs embedding gascn can call it themselves, or not.

use std::sync::OnceLock;

/// Blocks up to this size come from the heap instead of their own `mmap` (bytes).
pub const MMAP_THRESHOLD: usize = 1 << 30;

/// Free heap kept rather than returned to the system (bytes).
pub const TRIM_THRESHOLD: usize = 1 << 30;

static TUNED: OnceLock<bool> = OnceLock::new();

/// Sets glibc's `M_MMAP_THRESHOLD` to [`MMAP_THRESHOLD`] and `M_TRIM_THRESHOLD` to
/// [`TRIM_THRESHOLD`], once per process; returns whether both were accepted (always `false`
/// on platforms without glibc, where it does nothing).
pub fn reuse_freed_memory() -> bool {
    *TUNED.get_or_init(set_thresholds)
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn set_thresholds() -> bool {
    let as_int = |v: usize| libc::c_int::try_from(v).unwrap_or(libc::c_int::MAX);
    // SAFETY: mallopt only changes allocator parameters; both values are in range.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, as_int(MMAP_THRESHOLD)) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, as_int(TRIM_THRESHOLD)) == 1
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set_thresholds() -> bool {
    false
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_accepts_the_thresholds() {
        assert!(super::reuse_freed_memory());
        assert!(
            super::reuse_freed_memory(),
            "a second call reports the same"
        );
    }
}

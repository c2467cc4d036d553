//! A test hook: hold the process at a chosen point, so that end-to-end tests kill or interrupt
//! it exactly there instead of guessing with timers (the CI machine is shared, so any timing
//! is noise).
//!
//! `GASCN_TEST_STALL=POINT` names the point:
//! - `write:NAME` — inside an atomic write of a file named `NAME`
//!   ([`crate::io::write_atomic`], which every file gascn writes goes through), once its
//!   temporary file is complete and before it is renamed over `NAME`: a kill there leaves the
//!   temporary file behind, as a kill in the middle of a write does;
//! - `PHASE@STEP` — in [`crate::train::Trainer::run`], at the start of a phase of optimiser
//!   step `STEP` (1-based): `data`, `forward`, `loss`, `backward`, `optimizer`; or after step
//!   `STEP`: `validation`, `checkpoint`.
//!
//! The first time the process reaches the point it prints `gascn test hook: stalled at POINT`
//! on stderr and waits until the file named by `GASCN_TEST_RELEASE` exists (forever when that
//! is unset: the test kills it), then carries on as if nothing happened. While it waits, the
//! trainer's hooks keep the thread working in libtorch (one small matrix product after
//! another, as a long forward pass would), and print `gascn test hook: stop requested` once the
//! run's stop flag is set, so a test knows that its Ctrl-C was handled before it goes on.
//!
//! Without the variable (every run outside the tests) a hook costs an atomic load after the
//! first, which reads the environment.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

/// The variable naming the point to stall at.
pub(crate) const STALL_VAR: &str = "GASCN_TEST_STALL";
/// The variable naming the file whose existence releases the stall.
pub(crate) const RELEASE_VAR: &str = "GASCN_TEST_RELEASE";

struct Hook {
    point: String,
    release: Option<PathBuf>,
    fired: AtomicBool,
}

fn hook() -> Option<&'static Hook> {
    static HOOK: OnceLock<Option<Hook>> = OnceLock::new();
    HOOK.get_or_init(|| {
        let point = std::env::var(STALL_VAR).ok().filter(|p| !p.is_empty())?;
        Some(Hook {
            point,
            release: std::env::var_os(RELEASE_VAR).map(PathBuf::from),
            fired: AtomicBool::new(false),
        })
    })
    .as_ref()
}

/// Stalls here when `GASCN_TEST_STALL` names `point` (built only when the variable is set),
/// the first time any thread gets here; see the [module docs](self). `work` runs over and over
/// while the thread waits (its error ends the stall and is returned); `stop` is the run's
/// stop flag, reported once when set.
pub(crate) fn stall<E>(
    point: impl FnOnce() -> String,
    stop: Option<&AtomicBool>,
    mut work: impl FnMut() -> Result<(), E>,
) -> Result<(), E> {
    let Some(hook) = hook() else {
        return Ok(());
    };
    if point() != hook.point || hook.fired.swap(true, Ordering::SeqCst) {
        return Ok(());
    }
    eprintln!("gascn test hook: stalled at {}", hook.point);
    let mut told = false;
    loop {
        if !told && stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
            eprintln!("gascn test hook: stop requested");
            told = true;
        }
        if hook.release.as_ref().is_some_and(|r| r.exists()) {
            return Ok(());
        }
        work()?;
        std::thread::yield_now();
    }
}

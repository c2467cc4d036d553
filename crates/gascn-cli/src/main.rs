//! `gascn-cli`: the command-line front end of gascn. Argument parsing and printing only; every
//! computation lives in `gascn-core`.

use std::process::ExitCode;

mod commands;

fn main() -> ExitCode {
    restore_sigpipe();
    match commands::run(std::env::args_os()) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", message(&err));
            ExitCode::from(commands::EXIT_FAILURE)
        }
    }
}

/// The cause chain, outermost first: "<context>: <cause>: <cause>". A cause whose text the
/// message already ends with is left out: gascn-core's errors show their OS error in their
/// own text (`/a/b.ply: No such file or directory`) and also expose it as their source.
fn message(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain().map(ToString::to_string) {
        if text.is_empty() {
            text = cause;
        } else if !text.ends_with(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}

/// Rust starts programs with SIGPIPE ignored, so printing to a pipe whose reader has gone
/// (`gascn-cli model-info | head -3`) fails with `EPIPE` and `println!` panics on it, with a
/// backtrace. The default disposition ends the process quietly instead, as it ends `cat` or
/// `grep`. Nothing is left half-done by that: every file gascn writes is written atomically
/// (a temporary file renamed into place), and a training run resumes from its last save.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: `signal` with a valid signal number and `SIG_DFL` only changes the process's
    // disposition for SIGPIPE; no handler runs Rust code.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}

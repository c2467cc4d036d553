//! `gascn-cli`: the command-line front end of gascn. Argument parsing and printing only; every
//! computation lives in `gascn-core`.

use std::process::ExitCode;

mod commands;

fn main() -> ExitCode {
    restore_sigpipe();
    match commands::run(std::env::args_os()) {
        Ok(code) => code,
        Err(err) => {
            // The cause chain, outermost first: "error: <context>: <cause>: <cause>".
            let chain: Vec<String> = err.chain().map(ToString::to_string).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::from(commands::EXIT_FAILURE)
        }
    }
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

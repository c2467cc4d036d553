//! `gascn-cli`: the command-line front end of gascn. Argument parsing and printing only; every
//! computation lives in `gascn-core`.

use std::process::ExitCode;

mod commands;

fn main() -> ExitCode {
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

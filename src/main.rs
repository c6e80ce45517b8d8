//! The `sift` binary: parses the command line and dispatches to `cli`.

#[cfg(feature = "app")]
mod app;
mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            // The reader of our output went away (`sift inspect ... | head`): not an error.
            ExitCode::SUCCESS
        }
        Err(e) => {
            // One line: the error and its causes, then the flag that helps, if one does.
            #[allow(clippy::print_stderr)]
            {
                match cli::hint(&e) {
                    Some(hint) => eprintln!("error: {e:#} ({hint})"),
                    None => eprintln!("error: {e:#}"),
                }
            }
            ExitCode::FAILURE
        }
    }
}

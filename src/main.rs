//! The `sift` binary: parses the command line and dispatches to `cli`.

#[cfg(feature = "app")]
mod app;
mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // A panic that the library contains (the parquet crate's, on a damaged LeRobot file) comes
    // back as an error naming the file; the default hook would print it first as if the
    // program had crashed. Every other panic is printed as usual.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !sift::formats::lerobot::panic_is_contained() {
            default_hook(info);
        }
    }));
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

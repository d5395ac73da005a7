//! The `deeplight` binary: parses the command line and runs it
//! (`deeplight::cli`, one file per command), mapping failures to one
//! `error: ...` line and an exit code.

use clap::Parser;
use deeplight::cli::{is_interrupted, run, usage_error_line, Cli};
use deeplight::gpu::{validation_error_count, validation_requested};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // --help, --version and a bare `deeplight scene` print help as clap does.
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => {
            // Every failure of the program is one `error: ...` line (scripts
            // and tests rely on it); clap's usage errors span several lines.
            eprintln!("error: {}", usage_error_line(&e.render().to_string()));
            return ExitCode::from(2);
        }
    };
    let result = run(cli);
    let validation_errors = validation_error_count();
    match result {
        Err(e) if is_interrupted(&e) => {
            eprintln!("error: interrupted (Ctrl-C); no output written");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
        Ok(()) if validation_requested() && validation_errors > 0 => {
            eprintln!("error: {validation_errors} Vulkan validation error(s), see above");
            ExitCode::from(3)
        }
        Ok(()) => ExitCode::SUCCESS,
    }
}

//! `cand-gpu`: the command line. Each subcommand lives in `cli/`.

mod cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Before any thread starts: keeps the Vulkan loader's XDG_RUNTIME_DIR warning out of our output.
    cand_gpu::gpu::quiet_loader();
    // Ctrl-C, `kill` or a closed terminal removes every unfinished output and exits 130, 143 or 129.
    if let Err(e) = cand_gpu::output::clean_up_on_signals() {
        eprintln!("error: cannot install the signal handlers that remove unfinished outputs: {e}");
        return ExitCode::FAILURE;
    }
    match cli::run(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        // A reader that stops early (`| head`) is not an error.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            // Model errors come formatted with their places; others get one line with causes.
            match e.downcast_ref::<cand_gpu::model::LoadError>() {
                Some(cand_gpu::model::LoadError::Model(m)) => eprint!("{m}"),
                _ => eprintln!("error: {}", chain(&e)),
            }
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each cause said once: library errors already quote
/// their source in their own message (`cannot read …: No such file`), so a cause whose text
/// is already there is not repeated.
fn chain(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

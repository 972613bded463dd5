//! `trolley`: the user's front door to the pipeline (the commands are `trolley::cli`).

fn main() {
    std::process::exit(quiet_on_closed_stdout(|| {
        trolley::cli::main(std::env::args().collect())
    }))
}

/// Runs `main`; when standard output's reader goes away (`trolley topics | head -1`) the write
/// that `println!` fails on ends the command quietly, exit 0, as the pipe's reader asked — the
/// panic it raises is recognised and silenced, and unwinds, so that files being written are
/// removed as on any other early end. Any other panic is reported as usual.
fn quiet_on_closed_stdout(main: impl FnOnce() -> i32 + std::panic::UnwindSafe) -> i32 {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !is_closed_stdout(info.payload()) {
            report(info);
        }
    }));
    match std::panic::catch_unwind(main) {
        Ok(code) => code,
        Err(payload) if is_closed_stdout(payload.as_ref()) => 0,
        Err(payload) => std::panic::resume_unwind(payload),
    }
}

/// The panic of a print to a standard output whose reader closed it.
fn is_closed_stdout(payload: &(dyn std::any::Any + Send)) -> bool {
    let message = payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())
        .unwrap_or("");
    message.starts_with("failed printing to stdout") && message.contains("Broken pipe")
}

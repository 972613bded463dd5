//! The `trolley-estimator` binary; the process lives in [`trolley_estimator::cli`] so that `trolley demo` can run
//! the same code as a child process of the `trolley` executable.

fn main() {
    std::process::exit(trolley_estimator::cli::main(std::env::args()));
}

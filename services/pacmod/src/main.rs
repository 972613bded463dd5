//! The `trolley-pacmod` binary; the process lives in [`trolley_pacmod::cli`] so that `trolley demo` can run
//! the same code as a child process of the `trolley` executable.

fn main() {
    std::process::exit(trolley_pacmod::cli::main(std::env::args()));
}

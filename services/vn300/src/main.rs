//! The `trolley-vn300` binary; the process lives in [`trolley_vn300::cli`] so that `trolley demo` can run
//! the same code as a child process of the `trolley` executable.

fn main() {
    std::process::exit(trolley_vn300::cli::main(std::env::args()));
}

//! `trolley`: the user's front door to the pipeline (the commands are `trolley::cli`).

fn main() {
    std::process::exit(trolley::cli::main(std::env::args().collect()))
}

//! The `medrob` command line. Exit codes: 0 all expectations met, 1 an expectation failed
//! (or the run stopped early), 2 bad input (scene, flags, assets). Each command is a module
//! of [`medrob::cli`].

fn main() -> std::process::ExitCode {
    medrob::cli::main()
}

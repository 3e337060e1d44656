//! `formation`: see `formation --help`.
fn main() -> std::process::ExitCode {
    orchestrator::cli::main()
}

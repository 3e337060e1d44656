//! The plant process of a formation run; started by `formation run`.
fn main() -> std::process::ExitCode {
    plant::process::main()
}

//! An agent process of a formation run (one or more robots' controllers); started by
//! `formation run`.
fn main() -> std::process::ExitCode {
    agents::process::main()
}

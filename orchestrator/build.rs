//! Records `git describe --always` of the checkout, when there is one, for summary.json's
//! provenance (`FORMATION_GIT_DESCRIBE`).

fn main() {
    println!("cargo:rerun-if-changed=../.git/HEAD");
    println!("cargo:rerun-if-changed=../.git/refs/heads");
    let out = std::process::Command::new("git")
        .args(["describe", "--always", "--tags"])
        .output();
    if let Ok(o) = out
        && o.status.success()
    {
        let d = String::from_utf8_lossy(&o.stdout).trim().to_string();
        if !d.is_empty() {
            println!("cargo:rustc-env=FORMATION_GIT_DESCRIBE={d}");
        }
    }
}

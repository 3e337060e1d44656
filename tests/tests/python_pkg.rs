//! `import formation` (issue 30): the wheel of `python/` built and installed into the project's
//! venv both ways a user would (`pip install ./python`, then `maturin develop --release`), its
//! `formation` command, its pytest suite (runs, `Sim`, the Gymnasium and PettingZoo checkers, a
//! Python controller through `Sim` and through `--external`) and its examples.
//!
//! One test: the steps share one venv and one build, and must run in this order.

use formation_tests::{bin_dir, python, temp_dir, wait_with_watchdog};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the repository")
        .to_path_buf()
}

/// `program args...` in the venv (its bin first on PATH, VIRTUAL_ENV set), from `dir`, with a
/// watchdog; must exit 0. Returns stdout.
fn in_venv(program: &str, args: &[&str], dir: &Path, limit: Duration) -> String {
    in_venv_with(program, args, dir, limit, &[])
}

/// [`in_venv`] with more environment variables.
fn in_venv_with(
    program: &str,
    args: &[&str],
    dir: &Path,
    limit: Duration,
    env: &[(&str, &str)],
) -> String {
    let venv = python().parent().and_then(Path::parent).expect(".venv");
    let path = format!(
        "{}:{}",
        venv.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let child = Command::new(program)
        .args(args)
        .current_dir(dir)
        .env("VIRTUAL_ENV", venv)
        .env("PATH", path)
        .env_remove("FORMATION_PYTHON")
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("start {program}: {e}"));
    let out = wait_with_watchdog(child, limit);
    let (o, e) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(
        out.status.success(),
        "{program} {args:?} failed ({:?}):\n{o}\n{e}",
        out.status
    );
    o.into_owned()
}

#[test]
fn the_wheel_installs_both_ways_and_passes_its_tests() {
    // The workspace's own build first, so the wheel's build only adds the extension.
    bin_dir();
    let py = python().display().to_string();
    let root = repo();
    let release = bin_dir().file_name().is_some_and(|n| n == "release");
    let build = Duration::from_mins(40);
    // 1. `pip install ./python`, as the README says, with the venv's pinned maturin.
    in_venv(
        &py,
        &[
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-build-isolation",
            "./python",
        ],
        &root,
        build,
    );
    // Outside the repository, so the installed package is the one imported.
    let away = temp_dir("wheel");
    let v = in_venv(
        "formation",
        &["--version"],
        away.path(),
        Duration::from_mins(1),
    );
    assert!(v.starts_with("formation "), "{v}");
    let s = in_venv(
        &py,
        &[
            "-c",
            "import formation; print(formation.run('paper-line', duration=0.2, plots=False).summary['steps'])",
        ],
        away.path(),
        Duration::from_mins(2),
    );
    assert_eq!(s.trim(), "400", "0.2 s of 0.5 ms steps");
    // 2. `maturin develop`, the editable install the pytest suite runs against.
    let mut dev = vec!["develop", "--quiet", "-m", "python/Cargo.toml"];
    if release {
        dev.push("--release");
    }
    in_venv("maturin", &dev, &root, build);
    in_venv(
        &py,
        &[
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ],
        &root,
        Duration::from_mins(20),
    );
    for example in ["compare_controllers.py", "random_search.py"] {
        let out = in_venv(
            &py,
            &[&format!("{}/python/examples/{example}", root.display())],
            away.path(),
            Duration::from_mins(10),
        );
        assert!(!out.trim().is_empty(), "{example} printed nothing");
    }
}

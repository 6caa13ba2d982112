//! The Python package (python/): built and installed with pip into a virtual environment, as a user installs it
//! (`pip install ./python`, maturin from the package registry), then its pytest suite (python/tests) run against
//! the `dexco` binary built with these tests. The environment is kept under the target directory between runs,
//! so only the first run downloads numpy, pytest and mujoco 3.17.0; the package itself is rebuilt every run. A
//! PostgreSQL server started here is the store the suite's shared-store test writes and reads.

mod common;
// Only the server's start and URL are used here.
#[allow(dead_code)]
use common::pg_server::PgServer;
use std::path::{Path, PathBuf};
use std::process::Command;

fn run(what: &str, cmd: &mut Command) {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {what}: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{}", String::from_utf8_lossy(&out.stdout));
}

/// The cached environment, created with its test dependencies if missing.
fn venv() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("python-venv");
    let python = dir.join("bin").join("python");
    if !python.is_file() {
        run(
            "python3 -m venv",
            Command::new("python3").args(["-m", "venv"]).arg(&dir),
        );
    }
    // Already satisfied requirements are not looked up again.
    run(
        "pip install the test dependencies",
        Command::new(&python).args([
            "-m",
            "pip",
            "install",
            "-q",
            "--disable-pip-version-check",
            "numpy",
            "pytest",
            "mujoco==3.17.0",
        ]),
    );
    dir
}

#[test]
fn the_python_package_installs_and_passes_its_tests() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = venv().join("bin").join("python");
    let pg = PgServer::start();
    run(
        "pip install ./python",
        Command::new(&python).current_dir(root).args([
            "-m",
            "pip",
            "install",
            "-q",
            "--disable-pip-version-check",
            "--force-reinstall",
            "--no-deps",
            "./python",
        ]),
    );
    run(
        "pytest python/tests",
        Command::new(&python)
            .current_dir(root)
            .args([
                "-m",
                "pytest",
                "-q",
                "-p",
                "no:cacheprovider",
                "python/tests",
            ])
            .env("DEXCO_BIN", common::DEXCO_BIN)
            .env("DEXCO_TEST_POSTGRES", pg.url()),
    );
}

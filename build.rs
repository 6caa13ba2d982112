//! Fetches MuJoCo 3.17.0 for dexco from the PyPI wheel, so that a fresh clone builds with plain `cargo`.
//!
//! mujoco-rs links `-lmujoco` from the directory that `pkgconfig/mujoco.pc` names (`.mujoco/lib` in this
//! checkout, found through `PKG_CONFIG_PATH` set in `.cargo/config.toml`). Linking happens only when dexco's own
//! targets are linked, which is after this script has run, so the library only has to exist by then.
//! `MUJOCO_DYNAMIC_LINK_DIR` cannot be used instead: mujoco-rs checks that directory before this script runs.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

const MUJOCO_VERSION: &str = "3.17.0";
const LIBRARY: &str = "libmujoco.so.3.17.0";
/// sha256 of `mujoco/libmujoco.so.3.17.0` inside `mujoco-3.17.0-cp311-...-manylinux_2_28_x86_64.whl`.
const LIBRARY_SHA256: &str = "23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad";

fn main() {
    let started = std::time::SystemTime::now();
    println!("cargo::rerun-if-changed=build.rs");
    let manifest =
        PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let root = manifest.join(".mujoco");
    let lib_dir = root.join("lib");
    let library = lib_dir.join(LIBRARY);
    println!("cargo::rerun-if-changed={}", library.display());

    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    if os != "linux" || arch != "x86_64" {
        fail(&format!(
            "dexco fetches MuJoCo for x86_64 Linux only (this target is {arch}-{os}); \
             put libmujoco {MUJOCO_VERSION} in {} by hand",
            lib_dir.display()
        ));
    }

    if !library.is_file() || sha256(&library) != LIBRARY_SHA256 {
        fetch(&root, &lib_dir, &library);
        // The library was written during this run, so cargo would count it as changed since the run and run this
        // script again — and rebuild dexco — on the next build (a fresh clone's `cargo run` after `cargo test`).
        // Dated to just before the run, it counts as the input this run saw.
        let before = started - std::time::Duration::from_secs(2);
        let _ = std::fs::File::options()
            .write(true)
            .open(&library)
            .and_then(|f| f.set_modified(before));
    }
    let link = lib_dir.join("libmujoco.so");
    if std::fs::read_link(&link).ok().as_deref() != Some(Path::new(LIBRARY)) {
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(LIBRARY, &link)
            .unwrap_or_else(|e| fail(&format!("cannot create {}: {e}", link.display())));
    }
    // Without an rpath the binaries and test executables could not find the library at run time.
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    println!(
        "cargo::rustc-env=DEXCO_MUJOCO_LIB_DIR={}",
        lib_dir.display()
    );
    git_commit(&manifest);
}

/// Passes the checkout's git commit to the crate as `DEXCO_GIT_COMMIT` (empty outside a git checkout), so that
/// a run records the commit of the binary that made it, with `-dirty` when what it builds has uncommitted
/// changes; reruns when HEAD or the branch it points at moves, or a source changes.
fn git_commit(manifest: &Path) {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .current_dir(manifest)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let mut commit = git(&["rev-parse", "HEAD"]).unwrap_or_default();
    if !commit.is_empty() {
        let built = ["src", "hands", "Cargo.toml", "Cargo.lock", "build.rs"];
        let mut status = vec!["status", "--porcelain", "--untracked-files=no", "--"];
        status.extend(built);
        if git(&status).is_some_and(|s| !s.is_empty()) {
            commit.push_str("-dirty");
        }
        for path in built {
            watch(Some(manifest.join(path).display().to_string()));
        }
        for file in ["HEAD", "packed-refs"] {
            watch(git(&[
                "rev-parse",
                "--path-format=absolute",
                "--git-path",
                file,
            ]));
        }
        if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
            watch(git(&[
                "rev-parse",
                "--path-format=absolute",
                "--git-path",
                &branch,
            ]));
        }
    }
    println!("cargo::rustc-env=DEXCO_GIT_COMMIT={commit}");
}

/// Reruns the build script when `path` changes (a path that does not exist would rerun it on every build).
fn watch(path: Option<String>) {
    if let Some(p) = path.filter(|p| Path::new(p).exists()) {
        println!("cargo::rerun-if-changed={p}");
    }
}

/// Downloads the wheel with pip, unpacks the library and headers, and verifies the library's checksum.
fn fetch(root: &Path, lib_dir: &Path, library: &Path) {
    let python = ["python3", "python"]
        .into_iter()
        .find(|p| Command::new(p).arg("--version").output().is_ok_and(|o| o.status.success()))
        .unwrap_or_else(|| {
            fail("python3 is needed once to fetch MuJoCo from PyPI: install it (Debian/Ubuntu: apt-get install python3 python3-pip)")
        });
    let wheel_dir = root.join("wheel");
    std::fs::create_dir_all(&wheel_dir)
        .unwrap_or_else(|e| fail(&format!("cannot create {}: {e}", wheel_dir.display())));
    let out = Command::new(python)
        .args([
            "-m",
            "pip",
            "download",
            "--no-deps",
            "--only-binary=:all:",
            "--python-version",
            "3.11",
        ])
        .args([
            "--platform",
            "manylinux_2_28_x86_64",
            "--disable-pip-version-check",
            "-q",
            "-d",
        ])
        .arg(&wheel_dir)
        .arg(format!("mujoco=={MUJOCO_VERSION}"))
        .output()
        .unwrap_or_else(|e| fail(&format!("cannot run {python} -m pip: {e}")));
    if !out.status.success() {
        fail(&format!(
            "`{python} -m pip download mujoco=={MUJOCO_VERSION}` failed; pip must be installed \
             (Debian/Ubuntu: apt-get install python3-pip) and PyPI reachable. pip said: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let wheel = std::fs::read_dir(&wheel_dir)
        .ok()
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .unwrap_or_else(|| {
            fail(&format!(
                "pip reported success but left no wheel in {}",
                wheel_dir.display()
            ))
        });

    // Unpack into a temporary folder, then move into place, so that an interrupted build never leaves half a library.
    let staging = root.join(format!("staging-{}", std::process::id()));
    let script = r#"
import sys, zipfile, os
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name == "mujoco/libmujoco.so.3.17.0":
            target = os.path.join(dest, "lib", "libmujoco.so.3.17.0")
        elif name.startswith("mujoco/include/mujoco/") and not name.endswith("/"):
            target = os.path.join(dest, "include", name[len("mujoco/include/"):])
        else:
            continue
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with open(target, "wb") as f:
            f.write(z.read(name))
"#;
    let status = Command::new(python)
        .args(["-c", script])
        .arg(&wheel)
        .arg(&staging)
        .status();
    if !status.is_ok_and(|s| s.success()) {
        fail(&format!("could not unpack {}", wheel.display()));
    }
    let staged_lib = staging.join("lib").join(LIBRARY);
    let digest = if staged_lib.is_file() {
        sha256(&staged_lib)
    } else {
        String::new()
    };
    if digest != LIBRARY_SHA256 {
        let _ = std::fs::remove_dir_all(&staging);
        fail(&format!(
            "{} has sha256 {digest:?}, expected {LIBRARY_SHA256}: the download is corrupt or not MuJoCo {MUJOCO_VERSION}",
            wheel.display()
        ));
    }
    let _ = std::fs::remove_dir_all(root.join("include"));
    let _ = std::fs::remove_dir_all(lib_dir);
    for sub in ["lib", "include"] {
        std::fs::rename(staging.join(sub), root.join(sub))
            .unwrap_or_else(|e| fail(&format!("cannot move MuJoCo into {}: {e}", root.display())));
    }
    let _ = std::fs::remove_dir_all(&staging);
    let _ = std::fs::remove_dir_all(&wheel_dir);
    assert!(library.is_file());
}

fn sha256(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_default();
    Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A build-script error that says what to do, without a backtrace.
fn fail(message: &str) -> ! {
    println!("cargo::error=dexco: {message}");
    std::process::exit(1);
}

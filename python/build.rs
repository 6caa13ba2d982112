//! Lets the extension module find MuJoCo at import: the dexco library's build script fetches libmujoco into the
//! checkout's `.mujoco/lib`, and its own rpath reaches only dexco's binaries and tests, so this module carries
//! the same directory as its rpath.

fn main() {
    let manifest = std::path::PathBuf::from(
        std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"),
    );
    let lib_dir = manifest
        .parent()
        .expect("python/ sits in the dexco checkout")
        .join(".mujoco")
        .join("lib");
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    println!(
        "cargo::rustc-env=DEXCO_MUJOCO_LIB_DIR={}",
        lib_dir.display()
    );
}

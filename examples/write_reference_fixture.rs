//! Writes `tests/fixtures/reference_kinematics.json` from the Menagerie Allegro model, the figures the kinematics
//! test checks the generated hand against:
//!
//! `DEXCO_REFERENCE_DIR=/path/to/reference cargo run --release --example write_reference_fixture`
//!
//! (the folder holding `menagerie_wonik_allegro/`; by default `../shared/reference` beside the repository). The
//! fixture's `provenance` names the reference file by its sha256.

use sha2::{Digest, Sha256};

// The reference's loader and figures are the kinematics test's own; an example cannot import a test module.
#[path = "../tests/common/reference.rs"]
mod reference;

fn main() {
    let Some(model) = reference::reference_model() else {
        eprintln!(
            "write_reference_fixture: the reference model {} is missing",
            reference::reference_path().display()
        );
        std::process::exit(2);
    };
    let reference_file =
        std::fs::read(reference::reference_path()).expect("the model was just read");
    let sha256: String = Sha256::digest(&reference_file)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let provenance = serde_json::json!({
        "source": "MuJoCo Menagerie wonik_allegro right_hand.xml (menagerie_wonik_allegro/right_hand.xml of the project's shared reference)",
        "sha256": sha256,
        "how": "compiled by MuJoCo 3.17 without its meshes (reference_model() in tests/common/reference.rs); fingertip capsule centres in the palm frame (m) by mj_forward at each pose; ranges and kp read from the compiled model",
        "written_by": "cargo run --release --example write_reference_fixture",
        "license": "figures computed from the MuJoCo Menagerie model (Apache-2.0, see its LICENSE)",
    });
    let figures = reference::figures_of(&model, provenance);
    let path = reference::fixture_path();
    std::fs::create_dir_all(path.parent().expect("the fixture path has a folder"))
        .and_then(|()| {
            std::fs::write(
                &path,
                serde_json::to_string_pretty(&figures).expect("figures serialise") + "\n",
            )
        })
        .unwrap_or_else(|e| {
            eprintln!(
                "write_reference_fixture: cannot write {}: {e}",
                path.display()
            );
            std::process::exit(1)
        });
    println!("wrote {}", path.display());
}

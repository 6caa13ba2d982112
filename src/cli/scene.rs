//! `dexco scene`: write the MJCF of a hand and object, with the settled start as keyframe `home`.

use super::{DesignArgs, Failure, write_file};
use crate::scene::{ObjectSpec, Scene};
use crate::settings::Preset;
use std::path::PathBuf;

/// The arguments of `dexco scene`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub design: DesignArgs,
    /// Object: cube, cylinder, prism, or a set member such as set10:3.
    #[arg(long, default_value = "cube")]
    pub object: String,
    /// The hand to start from: `default` (dexco's baseline) or `paper` (the Menagerie reference hand).
    #[arg(long, value_enum, default_value = "default")]
    pub preset: Preset,
    /// Where to write the MJCF.
    #[arg(long, value_name = "FILE.xml")]
    pub out: PathBuf,
}

/// Runs `dexco scene`.
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        design,
        object,
        preset,
        out,
    } = args;
    let (hand, design) = design.design(&preset.hand())?;
    let object = ObjectSpec::named(&object).map_err(Failure::input)?;
    let scene = Scene::build_on(hand, &design, &object).map_err(Failure::input)?;
    write_file(&out, &scene.to_xml())?;
    println!(
        "wrote {} ({} on the {} design, keyframe 'home')",
        out.display(),
        object.name,
        design.label()
    );
    Ok(())
}

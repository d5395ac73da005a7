//! `deeplight scene export`: a frame's normalised geometry as OBJ.

use super::args::{check_extension, FrameArg, SceneArg};
use crate::scene::write_obj;
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum SceneCommand {
    /// Write the normalised world-space geometry (object + ground) of one frame as OBJ.
    Export(ExportArgs),
}

#[derive(Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub scene: SceneArg,
    #[command(flatten)]
    pub frame: FrameArg,
    /// Output OBJ (`o object`, `o ground`, with vertex normals).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn export(args: ExportArgs) -> anyhow::Result<()> {
    check_extension(&args.out, "obj", "--out")?;
    let scene = args.scene.load()?;
    let geometry = scene.geometry_at(args.frame.time(&scene)?);
    write_obj(&geometry, &args.out)?;
    Ok(())
}

//! `volcast tf`: the transfer-function presets.

use anyhow::Result;
use clap::{Args, Subcommand};

#[derive(Args, Debug)]
pub struct TfArgs {
    #[command(subcommand)]
    pub command: TfCommand,
}

#[derive(Subcommand, Debug)]
pub enum TfCommand {
    /// List the presets.
    List,
    /// Print a preset (or a transfer-function file) as JSON, to start your own from.
    Show { name: String },
}

pub fn run(a: TfArgs) -> Result<i32> {
    match a.command {
        TfCommand::List => {
            for (name, about) in volcast::presets::list() {
                println!("{name:<14} {about}");
            }
        }
        TfCommand::Show { name } => {
            println!("{}", volcast_io::load_transfer_function(&name)?.to_json());
        }
    }
    Ok(0)
}

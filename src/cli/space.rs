//! `mpcfolio space show`: the configuration space that tuning searches.

use clap::Subcommand;
use mpcfolio_core::tune::autoselect::autoselect_space;
use mpcfolio_core::tune::model_tuner::select_classes;
use mpcfolio_core::Result;

#[derive(Subcommand, Debug)]
pub enum SpaceCommand {
    /// Print the space as JSON.
    Show {
        /// `auto` (the reference's AutoSelect classes), `all`, or a comma-separated list.
        #[arg(long, default_value = "auto", value_delimiter = ',')]
        models: Vec<String>,
        /// Write ConfigSpace's own JSON format (readable by the Python ConfigSpace package).
        #[arg(long)]
        configspace: bool,
    },
}

pub fn run(cmd: SpaceCommand) -> Result<()> {
    match cmd {
        SpaceCommand::Show {
            models,
            configspace,
        } => {
            let registry = crate::wiring::registry()?;
            let space = autoselect_space(&select_classes(&registry, &models)?)?;
            let json = if configspace {
                space.to_configspace_json()
            } else {
                space.to_json()
            };
            println!(
                "{}",
                serde_json::to_string_pretty(&json).expect("serialises")
            );
            Ok(())
        }
    }
}

use clap::Subcommand;
use mpcfolio_core::Result;

#[derive(Subcommand, Debug)]
pub enum BenchmarksCommand {
    /// Every benchmark with its dimensions, time step, control bounds and task.
    List {
        /// Print JSON lines instead of a table.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: BenchmarksCommand) -> Result<()> {
    let registry = crate::wiring::registry()?;
    match cmd {
        BenchmarksCommand::List { json } => {
            for (b, source) in registry.benchmarks() {
                let sim = match b.simulator() {
                    Ok(sim) => sim,
                    Err(e) => {
                        if json {
                            let line = serde_json::json!({
                                "name": b.name(), "description": b.description(),
                                "source": source.to_string(), "unavailable": e.to_string(),
                            });
                            println!("{line}");
                        } else {
                            println!("{}\n  {}\n  unavailable: {e}", b.name(), b.description());
                        }
                        continue;
                    }
                };
                let system = sim.system();
                let task = b.task();
                let bounds: Vec<String> = system
                    .control_names
                    .iter()
                    .zip(sim.control_bounds())
                    .map(|(n, (lo, hi))| format!("{n} ∈ [{lo}, {hi}]"))
                    .collect();
                if json {
                    let line = serde_json::json!({
                        "name": b.name(),
                        "description": b.description(),
                        "states": system.state_names,
                        "controls": system.control_names,
                        "dt": system.dt,
                        "control_bounds": sim.control_bounds(),
                        "task": task,
                        "source": source.to_string(),
                    });
                    println!("{line}");
                } else {
                    println!("{}", b.name());
                    println!("  {}", b.description());
                    println!(
                        "  state ({}): {}   controls ({}): {}   dt {}",
                        system.n(),
                        system.state_names.join(", "),
                        system.m(),
                        bounds.join(", "),
                        system.dt
                    );
                    println!(
                        "  task: from {:?} for {} steps; score = {}",
                        task.initial_state,
                        task.steps,
                        task.score.describe(&system.state_names)
                    );
                }
            }
        }
    }
    Ok(())
}

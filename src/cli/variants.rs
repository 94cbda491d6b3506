use clap::Subcommand;
use mpcfolio_benchmarks::gym_assets;
use mpcfolio_benchmarks::mujoco::{self, Variant, STANDARD_GRAVITY};
use mpcfolio_core::fsutil::write_atomic_bytes;
use mpcfolio_core::{Error, Result};
use mpcfolio_urdf::mjcf::{rewrite_mjcf, MjcfEdits};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum VariantsCommand {
    /// The gravity and morphology variants of the Gym robots (gym-extensions' catalogue).
    List {
        /// Print JSON lines instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write a robot's MJCF with changed gravity and/or a scaled body part.
    Write {
        /// Robot name (`hopper`, `HalfCheetah`, ...).
        #[arg(long)]
        robot: String,
        /// Gravity factor s: g = s·(−9.81) along z.
        #[arg(long)]
        gravity: Option<f64>,
        /// Body part to scale (`thigh`, `torso`, ...; see `variants list`).
        #[arg(long, requires = "scale")]
        part: Option<String>,
        /// Factor for every number of the `size` of the part's geoms (e.g. 1.25 Big, 0.75 Small).
        #[arg(long, requires = "part")]
        scale: Option<f64>,
        /// Output MJCF file.
        #[arg(short, long)]
        out: PathBuf,
    },
}

pub fn run(cmd: VariantsCommand) -> Result<()> {
    match cmd {
        VariantsCommand::List { json } => {
            for robot in &mujoco::ROBOTS {
                for v in mujoco::catalogue(robot) {
                    if v == Variant::Stock {
                        continue;
                    }
                    let name = format!("{}{}", robot.name, v.suffix());
                    if json {
                        let line = serde_json::json!({
                            "name": name, "robot": robot.name, "file": robot.file,
                            "change": v.describe(),
                        });
                        println!("{line}");
                    } else {
                        println!("{name:<34} {:<16} {}", robot.name, v.describe());
                    }
                }
            }
        }
        VariantsCommand::Write {
            robot,
            gravity,
            part,
            scale,
            out,
        } => {
            let robot = mujoco::robot(&robot)?;
            if gravity.is_none() && part.is_none() {
                return Err(Error::invalid(
                    "variants write",
                    "--gravity/--part",
                    "give a gravity factor, a part with a scale, or both",
                ));
            }
            let mut edits = MjcfEdits::default();
            if let Some(s) = gravity {
                if !s.is_finite() {
                    return Err(Error::invalid(
                        "variants write",
                        "--gravity",
                        format!("must be finite, got {s}"),
                    ));
                }
                edits.gravity = Some([0.0, 0.0, -s * STANDARD_GRAVITY]);
            }
            if let (Some(part), Some(scale)) = (part, scale) {
                if !(scale.is_finite() && scale > 0.0) {
                    return Err(Error::invalid(
                        "variants write",
                        "--scale",
                        format!("must be a finite number > 0, got {scale}"),
                    ));
                }
                let (_, geoms) = robot
                    .parts
                    .iter()
                    .find(|(p, _)| p.eq_ignore_ascii_case(&part))
                    .ok_or_else(|| {
                        let known: Vec<&str> = robot.parts.iter().map(|(p, _)| *p).collect();
                        Error::invalid(
                            "--part",
                            &part,
                            if known.is_empty() {
                                format!("{} has no morphology variants", robot.name)
                            } else {
                                format!("not a part of {}; known: {}", robot.name, known.join(", "))
                            },
                        )
                    })?;
                edits.geom_size_scales = geoms.iter().map(|g| (g.to_string(), scale)).collect();
            }
            let (path, text) = gym_assets::read_model(robot.file)?;
            let rewritten = rewrite_mjcf(&path.display().to_string(), &text, &edits)?;
            write_atomic_bytes(&out, rewritten.as_bytes())?;
            println!("wrote {} (from {})", out.display(), path.display());
        }
    }
    Ok(())
}

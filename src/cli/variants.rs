use clap::Subcommand;
use mpcfolio_benchmarks::gym_assets;
use mpcfolio_benchmarks::mujoco::{self, Variant, STANDARD_GRAVITY};
use mpcfolio_benchmarks::urdf_robots;
use mpcfolio_core::fsutil::write_atomic_bytes;
use mpcfolio_core::{number, Error, Result};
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
    /// Write a robot's MJCF with changed gravity and/or a scaled body part, or a URDF robot's
    /// (ours or your own file) with a scaled part.
    Write {
        /// Robot name (`hopper`, `HalfCheetah`, `acrobot-urdf`, ...).
        #[arg(long, required_unless_present = "urdf", conflicts_with = "urdf")]
        robot: Option<String>,
        /// A URDF file of your own.
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// Gravity factor s: g = s·(−9.81) along z.
        #[arg(long)]
        gravity: Option<f64>,
        /// Body part to scale (`thigh`, `torso`, ...; see `variants list`; for URDF robots also
        /// any link name).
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
            for robot in &urdf_robots::URDF_ROBOTS {
                for v in urdf_robots::catalogue(robot) {
                    if v == urdf_robots::UrdfVariant::Stock {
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
            urdf,
            gravity,
            part,
            scale,
            out,
        } => {
            if let Some(input) = &urdf {
                mpcfolio_core::fsutil::refuse_overwriting_inputs(&out, &[input], "variants write")?;
            }
            let urdf_robot = robot.as_deref().and_then(urdf_robots::robot);
            if urdf.is_some() || urdf_robot.is_some() {
                return write_urdf_variant(urdf, urdf_robot, gravity, part, scale, &out);
            }
            let robot = mujoco::robot(robot.as_deref().unwrap_or_default())?;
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
                check_scale(scale)?;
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

/// A part scaled beyond 1000× either way is no longer the robot (and its inertia, × s⁵,
/// would leave f64's comfortable range).
const SCALE_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e3;

fn check_scale(scale: f64) -> Result<()> {
    if SCALE_RANGE.contains(&scale) {
        Ok(())
    } else {
        Err(Error::invalid(
            "variants write",
            "--scale",
            format!(
                "must lie in [{}, {}], got {}",
                SCALE_RANGE.start(),
                SCALE_RANGE.end(),
                number::short(scale)
            ),
        ))
    }
}

/// A URDF variant: gravity is a simulator option (the benchmarks' `-gravity-*` variants), so
/// only morphology is written into the file.
fn write_urdf_variant(
    path: Option<PathBuf>,
    robot: Option<&'static urdf_robots::UrdfRobot>,
    gravity: Option<f64>,
    part: Option<String>,
    scale: Option<f64>,
    out: &std::path::Path,
) -> Result<()> {
    if gravity.is_some() {
        return Err(Error::invalid(
            "variants write",
            "--gravity",
            "gravity is a simulator option for URDF robots, not part of the file; use a \
             `<robot>-gravity-*` benchmark (see `variants list`)",
        ));
    }
    let (Some(part), Some(scale)) = (part, scale) else {
        return Err(Error::invalid(
            "variants write",
            "--part",
            "a URDF variant needs --part and --scale",
        ));
    };
    check_scale(scale)?;
    let (source, mut urdf, parts) = match (path, robot) {
        (Some(p), _) => (
            p.display().to_string(),
            mpcfolio_urdf::read_urdf(&p)?,
            &[][..],
        ),
        (None, Some(r)) => (r.file.to_string(), urdf_robots::parse_robot(r)?, r.parts),
        (None, None) => unreachable!("called with a URDF robot or file"),
    };
    let links = urdf_robots::part_links(&source, &urdf, parts, &part)?;
    let names: Vec<&str> = links.iter().map(String::as_str).collect();
    mpcfolio_urdf::scale_links(&source, &mut urdf, &names, scale)?;
    let text = mpcfolio_urdf::write_urdf(&urdf)?;
    write_atomic_bytes(out, text.as_bytes())?;
    println!(
        "wrote {} (from {source}: {} × {scale})",
        out.display(),
        links.join(", ")
    );
    Ok(())
}

//! Co-design of our URDF robots: a design file's parameters applied to the robot's URDF
//! ([`UrdfDesigner`]), validated, and simulated on Rapier with the robot's own task.

use crate::mujoco::STANDARD_GRAVITY;
use crate::urdf_robots::{parse_robot, part_links, robot_benchmark, UrdfRobot, URDF_ROBOTS};
use mpcfolio_core::codesign::{DesignParam, Designer, ParamKind, Realised};
use mpcfolio_core::plugin::Benchmark;
use mpcfolio_core::{Error, Result};
use mpcfolio_urdf::urdf_rs::{self, JointType};
use std::path::Path;
use std::sync::Arc;

/// One of our URDF robots as a co-design subject: its own URDF, or a user's in its place.
pub struct UrdfDesigner {
    robot: &'static UrdfRobot,
    /// A user's URDF that takes the robot's place (`codesign --urdf`): its name and robot.
    base: Option<(String, urdf_rs::Robot)>,
}

pub fn designers() -> Vec<UrdfDesigner> {
    URDF_ROBOTS
        .iter()
        .map(|robot| UrdfDesigner { robot, base: None })
        .collect()
}

impl UrdfDesigner {
    /// The name errors give the URDF that designs start from.
    fn source(&self) -> &str {
        self.base.as_ref().map_or(self.robot.file, |(name, _)| name)
    }

    /// The URDF that designs start from.
    fn base_urdf(&self) -> Result<urdf_rs::Robot> {
        match &self.base {
            Some((_, urdf)) => Ok(urdf.clone()),
            None => parse_robot(self.robot),
        }
    }

    /// The links (scale, length, mass) or joints (effort, damping) a parameter changes.
    fn targets(&self, source: &str, urdf: &urdf_rs::Robot, p: &DesignParam) -> Result<Vec<String>> {
        let field = |t: &str| format!("param ({}).targets {t:?}", p.name);
        let mut out = Vec::new();
        for t in &p.targets {
            if p.kind.on_joints() {
                let Some(joint) = urdf.joints.iter().find(|j| &j.name == t) else {
                    let known: Vec<&str> = urdf.joints.iter().map(|j| j.name.as_str()).collect();
                    return Err(Error::invalid(
                        source,
                        field(t),
                        format!("no such joint; known: {}", known.join(", ")),
                    ));
                };
                if p.kind == ParamKind::Effort && !self.robot.controls.contains(&t.as_str()) {
                    return Err(Error::invalid(
                        source,
                        field(t),
                        format!(
                            "is not actuated, so it has no effort limit to change; actuated: {}",
                            self.robot.controls.join(", ")
                        ),
                    ));
                }
                if matches!(joint.joint_type, JointType::Fixed) {
                    return Err(Error::invalid(
                        source,
                        field(t),
                        "is a fixed joint: it has no damping",
                    ));
                }
                out.push(t.clone());
            } else {
                let links = part_links(self.source(), urdf, self.robot.parts, t)
                    .map_err(|e| Error::invalid(source, field(t), e.to_string()))?;
                for l in links {
                    if p.kind == ParamKind::Length && mpcfolio_urdf::link_axis(urdf, &l).is_none() {
                        return Err(Error::invalid(
                            source,
                            field(t),
                            format!(
                                "link {l:?} has no axis to stretch along (it needs one child \
                                 joint, or a centre of mass off its origin)"
                            ),
                        ));
                    }
                    if !out.contains(&l) {
                        out.push(l);
                    }
                }
            }
        }
        Ok(out)
    }

    /// The design's URDF, and the links its parameters changed (in order, once each).
    fn apply(
        &self,
        params: &[DesignParam],
        values: &[f64],
    ) -> Result<(urdf_rs::Robot, Vec<String>)> {
        let source = self.source();
        let mut urdf = self.base_urdf()?;
        let mut changed: Vec<String> = Vec::new();
        for (p, &v) in params.iter().zip(values) {
            let targets = self.targets(source, &urdf, p)?;
            if !p.kind.on_joints() {
                for l in &targets {
                    if !changed.contains(l) {
                        changed.push(l.clone());
                    }
                }
            }
            let names: Vec<&str> = targets.iter().map(String::as_str).collect();
            match p.kind {
                ParamKind::Scale => mpcfolio_urdf::scale_links(source, &mut urdf, &names, v)?,
                ParamKind::Length => mpcfolio_urdf::stretch_links(source, &mut urdf, &names, v)?,
                ParamKind::Mass => mpcfolio_urdf::scale_link_masses(source, &mut urdf, &names, v)?,
                ParamKind::Effort | ParamKind::Damping => {
                    for joint in urdf.joints.iter_mut().filter(|j| targets.contains(&j.name)) {
                        if p.kind == ParamKind::Effort {
                            joint.limit.effort *= v;
                        } else {
                            joint
                                .dynamics
                                .get_or_insert(urdf_rs::Dynamics::default())
                                .damping = v;
                        }
                    }
                }
            }
        }
        mpcfolio_urdf::validate(source, &urdf)?;
        Ok((urdf, changed))
    }

    fn build(&self, urdf: urdf_rs::Robot, name: String) -> crate::urdf_robots::UrdfBenchmark {
        robot_benchmark(
            self.robot,
            urdf,
            [0.0, 0.0, -STANDARD_GRAVITY],
            name,
            format!("{}; a co-design design", self.robot.description),
            None,
        )
    }
}

/// A link's length: from its joint to its one child joint, or twice the distance to its
/// centre of mass when it has no child.
fn link_length(urdf: &urdf_rs::Robot, link: &str) -> f64 {
    let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let children: Vec<_> = urdf
        .joints
        .iter()
        .filter(|j| j.parent.link == link)
        .collect();
    match children.as_slice() {
        [one] => norm(one.origin.xyz.0),
        _ => urdf
            .links
            .iter()
            .find(|l| l.name == link)
            .map_or(0.0, |l| 2.0 * norm(l.inertial.origin.xyz.0)),
    }
}

impl Designer for UrdfDesigner {
    fn robot(&self) -> &str {
        self.robot.name
    }

    fn file_extension(&self) -> &str {
        "urdf"
    }

    fn check(&self, source: &str, params: &[DesignParam]) -> Result<()> {
        let urdf = self.base_urdf()?;
        for p in params {
            self.targets(source, &urdf, p)?;
        }
        Ok(())
    }

    fn realise(&self, params: &[DesignParam], values: &[f64], out: &Path) -> Result<Realised> {
        let (urdf, changed) = self.apply(params, values)?;
        // The simulator's own checks (positive masses, positive semi-definite inertias as
        // Rapier sees them, the joint tree) before any controller runs on the design.
        let bench = self.build(urdf.clone(), self.robot.name.to_string());
        bench.rapier()?;
        if let Some((a, b)) = mpcfolio_sim_rapier::overlapping_links(self.source(), &urdf)?
            .into_iter()
            .next()
        {
            return Err(Error::invalid(
                self.source(),
                "design",
                format!("links {a:?} and {b:?} overlap at the initial pose"),
            ));
        }
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
        let file = out.join("robot.urdf");
        mpcfolio_core::fsutil::write_atomic_bytes(
            &file,
            mpcfolio_urdf::write_urdf(&urdf)?.as_bytes(),
        )?;
        let total_mass = urdf.links.iter().map(|l| l.inertial.mass.value).sum();
        let total_effort = urdf
            .joints
            .iter()
            .filter(|j| self.robot.controls.contains(&j.name.as_str()))
            .map(|j| j.limit.effort.abs())
            .sum();
        let link_lengths = changed
            .into_iter()
            .map(|l| {
                let len = link_length(&urdf, &l);
                (l, len)
            })
            .collect();
        Ok(Realised {
            file: std::fs::canonicalize(&file).map_err(|e| Error::io(&file, e))?,
            total_mass,
            total_effort,
            link_lengths,
        })
    }

    fn benchmark(&self, name: &str, file: &Path) -> Result<Arc<dyn Benchmark>> {
        let urdf = mpcfolio_urdf::read_urdf(file)?;
        Ok(Arc::new(self.build(urdf, name.to_string())))
    }

    /// The user's URDF must simulate as this robot does: it is validated, built on Rapier
    /// with the robot's controls, and its state must be the robot's (same joints, same
    /// order), since the robot's task names those states.
    fn rebase(&self, source: &str, text: &str) -> Result<Arc<dyn Designer>> {
        let urdf = mpcfolio_urdf::parse_urdf(source, text)?;
        mpcfolio_urdf::validate(source, &urdf)?;
        mpcfolio_urdf::check_geometry_supported(source, &urdf)?;
        for control in self.robot.controls {
            if !urdf.joints.iter().any(|j| j.name == *control) {
                let known: Vec<&str> = urdf.joints.iter().map(|j| j.name.as_str()).collect();
                return Err(Error::invalid(
                    source,
                    format!("joint {control:?}"),
                    format!(
                        "{} drives this joint, and its task needs it; the file's joints: {}",
                        self.robot.name,
                        known.join(", ")
                    ),
                ));
            }
        }
        let stock = self.build(parse_robot(self.robot)?, self.robot.name.to_string());
        let theirs = self.build(urdf.clone(), self.robot.name.to_string());
        let states = |b: &crate::urdf_robots::UrdfBenchmark| -> Result<Vec<String>> {
            Ok(b.simulator()?.system().state_names.clone())
        };
        let (want, got) = (
            states(&stock)?,
            states(&theirs).map_err(|e| e.in_file(source))?,
        );
        if want != got {
            return Err(Error::invalid(
                source,
                "state",
                format!(
                    "is [{}], but {}'s task is defined on [{}]: the file needs the robot's \
                     moving joints",
                    got.join(", "),
                    self.robot.name,
                    want.join(", ")
                ),
            ));
        }
        Ok(Arc::new(UrdfDesigner {
            robot: self.robot,
            base: Some((source.to_string(), urdf)),
        }))
    }
}

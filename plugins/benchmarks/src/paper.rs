//! The paper's dataset lists (benchmarks.md §4): which benchmark and size each name means.

use mpcfolio_core::{Error, Result};

pub const META_TRAINING: [&str; 20] = [
    "HalfCheetah",
    "Hopper",
    "Walker2d",
    "Swimmer",
    "InvertedPendulum",
    "Reacher",
    "Pusher",
    "InvertedDoublePendulum",
    "Ant",
    "Humanoid",
    "HalfCheetahSmall",
    "ReacherSmall",
    "SwimmerSmall",
    "HopperGravityThreeQuarters",
    "Walker2dGravityOneAndHalf",
    "HalfCheetahGravityOneAndQuarter",
    "HalfCheetahBigThigh",
    "HopperSmallLeg",
    "Walker2dSmallTorso",
    "PusherMovingGoal",
];

pub const META_TEST: [&str; 12] = [
    "HopperSmall",
    "Walker2dSmall",
    "InvertedPendulumSmall",
    "HalfCheetahGravityHalf",
    "HopperGravityOneAndHalf",
    "HumanoidGravityHalf",
    "HalfCheetahSmallLeg",
    "HopperBigThigh",
    "HopperSmallTorso",
    "CartpoleSwingup",
    "PendulumSwingup",
    SOFT_ROBOT,
];

/// The paper's underwater soft robot: its data are not public; its dataset here is simulated on
/// our stand-in, the URDF soft arm (`SOFT_ROBOT_STAND_IN`), and labelled as such.
pub const SOFT_ROBOT: &str = "UnderwaterSoftRobot";
pub const SOFT_ROBOT_STAND_IN: &str = "soft-arm-urdf";

/// Dataset sizes: trajectories × steps of the regular and the "Small" datasets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    pub regular: (usize, usize),
    pub small: (usize, usize),
}

impl Sizes {
    /// The reference's shipped data: 100 × 200 and 10 × 20.
    pub const REFERENCE: Sizes = Sizes {
        regular: (100, 200),
        small: (10, 20),
    };
    /// The paper text's counts: 1000 and 100 trajectories, same lengths.
    pub const PAPER: Sizes = Sizes {
        regular: (1000, 200),
        small: (100, 20),
    };

    pub fn by_name(name: &str) -> Result<Sizes> {
        match name {
            "reference" => Ok(Sizes::REFERENCE),
            "paper" => Ok(Sizes::PAPER),
            other => Err(Error::invalid(
                "--sizes",
                other,
                "expected `reference` (100×200, small 10×20) or `paper` (1000×200, small 100×20)",
            )),
        }
    }
}

/// Seeds shared by every dataset of a size: variants then see the base robot's initial states
/// and control sequences (common random numbers).
pub const REGULAR_SEED: u64 = 100;
pub const SMALL_SEED: u64 = 101;

/// What one paper dataset name stands for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PaperDataset {
    pub name: &'static str,
    pub list: &'static str,
    /// The registered benchmark, or None when it cannot be simulated here.
    pub benchmark: Option<String>,
    pub small: bool,
}

/// Resolves a paper name: a benchmark name is a regular dataset; `<benchmark>Small` a small one
/// ("HalfCheetahSmall" is a small dataset, "HalfCheetahSmallLeg" a body-part variant).
pub fn resolve(name: &'static str, list: &'static str, known: &[&str]) -> PaperDataset {
    let analytic = match name {
        "CartpoleSwingup" => Some("cartpole-swingup"),
        "PendulumSwingup" => Some("pendulum-swingup"),
        SOFT_ROBOT => Some(SOFT_ROBOT_STAND_IN),
        _ => None,
    };
    let (benchmark, small) = if let Some(b) = analytic {
        (Some(b.to_string()), false)
    } else if known.contains(&name) {
        (Some(name.to_string()), false)
    } else if let Some(base) = name.strip_suffix("Small").filter(|b| known.contains(b)) {
        (Some(base.to_string()), true)
    } else {
        (None, false)
    };
    PaperDataset {
        name,
        list,
        benchmark,
        small,
    }
}

/// All 32 names, meta-training first.
pub fn datasets(known: &[&str]) -> Vec<PaperDataset> {
    META_TRAINING
        .iter()
        .map(|n| resolve(n, "meta-training", known))
        .chain(META_TEST.iter().map(|n| resolve(n, "meta-test", known)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_resolve_to_benchmarks_and_sizes() {
        let known = [
            "HalfCheetah",
            "HalfCheetahSmallLeg",
            "Hopper",
            "cartpole-swingup",
        ];
        let d = resolve("HalfCheetahSmall", "meta-training", &known);
        assert_eq!(d.benchmark.as_deref(), Some("HalfCheetah"));
        assert!(d.small);
        let d = resolve("HalfCheetahSmallLeg", "meta-test", &known);
        assert_eq!(d.benchmark.as_deref(), Some("HalfCheetahSmallLeg"));
        assert!(!d.small);
        let d = resolve("CartpoleSwingup", "meta-test", &known);
        assert_eq!(d.benchmark.as_deref(), Some("cartpole-swingup"));
        let soft = resolve(SOFT_ROBOT, "meta-test", &known);
        assert_eq!(soft.benchmark.as_deref(), Some(SOFT_ROBOT_STAND_IN));
        assert_eq!(resolve("NoSuchRobot", "meta-test", &known).benchmark, None);
        assert_eq!(datasets(&known).len(), 32);
    }
}

//! The design file (`design.toml`): parameters, constraints, objectives.

use crate::space::{ConfigSpace, Configuration, Hyperparameter};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What a design parameter changes.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, strum::Display, strum::VariantNames,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum ParamKind {
    /// Parts (or links) built s times as large: geometry and origins × s, mass × s³, inertia
    /// × s⁵, child joint origins × s.
    Scale,
    /// Links stretched s times along their own axis: mass × s, inertia as the stretch maps
    /// it, child joint origin along the axis × s.
    Length,
    /// Parts' mass and inertia × s (density; the shape stays).
    Mass,
    /// Joints' effort limit (or a MuJoCo motor's gear) × s: the control bound.
    Effort,
    /// Joints' viscous damping, set to the value (N·m·s/rad or N·s/m).
    Damping,
}

impl ParamKind {
    /// Whether the value is a factor (bounds must be > 0); damping is a value (≥ 0).
    pub fn is_factor(self) -> bool {
        !matches!(self, ParamKind::Damping)
    }
    /// Whether the targets are joints (else parts or links).
    pub fn on_joints(self) -> bool {
        matches!(self, ParamKind::Effort | ParamKind::Damping)
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ParamScale {
    #[default]
    Linear,
    Log,
}

/// One design parameter: one value, applied to every target (several targets tie them into a
/// symmetry group, e.g. the four legs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignParam {
    pub name: String,
    pub kind: ParamKind,
    /// Parts or links (scale, length, mass), or joints (effort, damping).
    pub targets: Vec<String>,
    pub lower: f64,
    pub upper: f64,
    #[serde(default)]
    pub scale: ParamScale,
    /// The default design's value: 1 for factors, required for damping.
    #[serde(default)]
    pub default: Option<f64>,
}

impl DesignParam {
    pub fn default_value(&self) -> f64 {
        self.default.unwrap_or(1.0)
    }
}

/// Feasibility constraints, checked before any controller is tuned.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    /// Σ of the links' masses at most this, kg.
    #[serde(default)]
    pub max_mass: Option<f64>,
    /// Σ of the actuated joints' effort limits at most this.
    #[serde(default)]
    pub max_effort: Option<f64>,
    /// Every changed link's length within [min, max], m.
    #[serde(default)]
    pub link_length: Option<[f64; 2]>,
}

/// Secondary objectives, beside the task score (always first).
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    Serialize,
    Deserialize,
    strum::Display,
    strum::VariantNames,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum Secondary {
    /// Total mass, kg.
    Mass,
    /// Control energy of the design's best controller: Σ‖u‖²·dt over its episode.
    Energy,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Objectives {
    #[serde(default)]
    pub secondary: Vec<Secondary>,
}

/// A design file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignFile {
    /// The robot (overridden by `--robot`).
    #[serde(default)]
    pub robot: Option<String>,
    #[serde(rename = "param")]
    pub params: Vec<DesignParam>,
    #[serde(default)]
    pub constraints: Constraints,
    #[serde(default)]
    pub objectives: Objectives,
}

impl DesignFile {
    /// Reads and checks a design file (what needs no robot; [`crate::codesign::Designer::check`]
    /// checks the targets).
    pub fn read(path: &Path) -> Result<Self> {
        let context = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: DesignFile = toml::from_str(&text).map_err(|e| {
            Error::invalid(
                &context,
                "design",
                e.to_string().trim_end().replace('\n', " "),
            )
        })?;
        file.check(&context)?;
        Ok(file)
    }

    pub fn check(&self, context: &str) -> Result<()> {
        let bad = |field: String, why: String| Err(Error::invalid(context, field, why));
        if self.params.is_empty() {
            return bad("param".into(), "no design parameter is declared".into());
        }
        let mut names = std::collections::HashSet::new();
        for (i, p) in self.params.iter().enumerate() {
            let field = |f: &str| format!("param[{i}] ({}).{f}", p.name);
            if p.name.is_empty()
                || !p
                    .name
                    .chars()
                    .all(|c| c.is_alphanumeric() || "_-.".contains(c))
            {
                return bad(
                    format!("param[{i}].name"),
                    format!("{:?}: use letters, digits, `_`, `-` and `.`", p.name),
                );
            }
            if !names.insert(p.name.as_str()) {
                return bad(field("name"), "is declared twice".into());
            }
            if p.targets.is_empty() {
                return bad(field("targets"), "names no part, link or joint".into());
            }
            let mut seen = std::collections::HashSet::new();
            if let Some(t) = p.targets.iter().find(|t| !seen.insert(t.as_str())) {
                return bad(field("targets"), format!("{t:?} is listed twice"));
            }
            if !(p.lower.is_finite() && p.upper.is_finite() && p.lower < p.upper) {
                return bad(
                    field("lower"),
                    format!(
                        "the bounds [{}, {}] are empty: need finite lower < upper",
                        p.lower, p.upper
                    ),
                );
            }
            if p.kind.is_factor() && p.lower <= 0.0 {
                return bad(
                    field("lower"),
                    format!("{}: a {} factor must stay > 0", p.lower, p.kind),
                );
            }
            if p.lower < 0.0 {
                return bad(field("lower"), format!("{}: damping must be ≥ 0", p.lower));
            }
            if p.scale == ParamScale::Log && p.lower <= 0.0 {
                return bad(
                    field("scale"),
                    format!("log needs lower > 0, got {}", p.lower),
                );
            }
            if p.kind == ParamKind::Damping && p.default.is_none() {
                return bad(
                    field("default"),
                    "damping needs the default design's value".into(),
                );
            }
            let d = p.default_value();
            if !(p.lower..=p.upper).contains(&d) {
                return bad(
                    field("default"),
                    format!("{d} is outside [{}, {}]", p.lower, p.upper),
                );
            }
        }
        // One target changed twice by the same kind would apply both factors: refuse.
        for (i, a) in self.params.iter().enumerate() {
            for b in &self.params[i + 1..] {
                if a.kind == b.kind {
                    if let Some(t) = a.targets.iter().find(|t| b.targets.contains(t)) {
                        return bad(
                            format!("param ({}).targets", b.name),
                            format!(
                                "{t:?} is also a target of {} of the same kind ({}): a symmetry \
                                 group is one parameter with several targets",
                                a.name, a.kind
                            ),
                        );
                    }
                }
            }
        }
        let c = &self.constraints;
        for (field, v) in [("max_mass", c.max_mass), ("max_effort", c.max_effort)] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return bad(format!("constraints.{field}"), format!("{v}: must be > 0"));
                }
            }
        }
        if let Some([lo, hi]) = c.link_length {
            if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo < hi) {
                return bad(
                    "constraints.link_length".into(),
                    format!("[{lo}, {hi}]: need 0 ≤ min < max"),
                );
            }
        }
        let mut seen = std::collections::HashSet::new();
        if let Some(s) = self.objectives.secondary.iter().find(|s| !seen.insert(**s)) {
            return bad(
                "objectives.secondary".into(),
                format!("{s} is listed twice"),
            );
        }
        Ok(())
    }

    /// The design space: one float per parameter, its default the default design.
    pub fn space(&self) -> Result<ConfigSpace> {
        let mut builder = ConfigSpace::builder();
        builder.name("Design");
        for p in &self.params {
            let h = Hyperparameter::float(&p.name, p.lower, p.upper).default(p.default_value());
            builder.add(match p.scale {
                ParamScale::Log => h.log(),
                ParamScale::Linear => h,
            });
        }
        builder.build()
    }

    /// A configuration's values, in parameter order.
    pub fn values(&self, config: &Configuration) -> Result<Vec<f64>> {
        self.params
            .iter()
            .map(|p| {
                config.get(&p.name).and_then(|v| v.as_f64()).ok_or_else(|| {
                    Error::invalid("design configuration", &p.name, "missing or not a number")
                })
            })
            .collect()
    }

    /// The constraint a realised design breaks, as a reason.
    pub fn broken_constraint(&self, r: &super::Realised) -> Option<String> {
        let c = &self.constraints;
        if let Some(max) = c.max_mass {
            if r.total_mass > max {
                return Some(format!(
                    "constraints.max_mass: total mass {:.4} kg > {max}",
                    r.total_mass
                ));
            }
        }
        if let Some(max) = c.max_effort {
            if r.total_effort > max {
                return Some(format!(
                    "constraints.max_effort: total effort {:.4} > {max}",
                    r.total_effort
                ));
            }
        }
        if let Some([lo, hi]) = c.link_length {
            if let Some((link, l)) = r.link_lengths.iter().find(|(_, l)| *l < lo || *l > hi) {
                return Some(format!(
                    "constraints.link_length: link {link:?} is {l:.4} m, outside [{lo}, {hi}]"
                ));
            }
        }
        None
    }
}

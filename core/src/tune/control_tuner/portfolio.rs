//! Control portfolios: controller configurations that worked on other robots, written so that
//! they transfer to a robot they were not tuned on.
//!
//! Cost weights do not transfer by state name (a pendulum has no cart). A member is therefore
//! *normalised* on the robot it was tuned on: each weight times the squared range of its state
//! (or control) over that robot's data, Q̃ᵢ = Qᵢ·rᵢ² (a state's range capped at one turn,
//! [`STATE_SCALE_CAP`]), and the optimizer's horizon in seconds.
//! States are matched across robots by [`Role`]: whether the task's goal set constrains the
//! state, and whether it is a velocity or a position. On the target robot a state of role ρ gets
//! the geometric mean of the member's normalised weights of role ρ, divided by its own squared
//! range, and a horizon of the member's seconds but never fewer steps than the space's default;
//! a role the member lacks takes the same kind (position or velocity) with the other
//! goal status; a kind the member lacks entirely does not map, and the member is skipped (or
//! refused with `strict`). Values are clamped into the target space's bounds, and the clamps are
//! reported.

use super::*;
use crate::space::Domain;

pub const CONTROL_PORTFOLIO_FORMAT: &str = "mpcfolio-control-portfolio";
/// 2: state scales capped at one turn ([`STATE_SCALE_CAP`]), so version 1's members mean
/// other weights.
pub const CONTROL_PORTFOLIO_VERSION: u32 = 2;

/// The optimizer hyperparameter that is a horizon in steps, mapped through seconds.
pub const HORIZON: &str = "horizon";

/// A state's scale is its data range up to one turn. Random-input data spin free joints through
/// many turns (the pendulum's angle spans 102 rad, the acrobot's up to 415) and drive carts and
/// velocities far past anything a controlled run visits, so a larger range says how far the
/// data wandered, not how large an error the cost weighs. Measured on the build's robots held
/// out by family, the cap lowered the pendulum's median held-out member from 2.53 to 2.00 s and
/// the double integrator's best from 2.80 to 2.20 s (BENCHMARKS.md, "Control tuning from its defaults").
/// Controls keep their range: uniform random inputs span the actuator's bounds.
pub const STATE_SCALE_CAP: f64 = std::f64::consts::TAU;

/// A velocity's finite-difference correlation must reach this (module docs of [`roles`]).
const VELOCITY_CORRELATION: f64 = 0.9;

/// How a state enters the task, which is what transfers between robots.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, strum::Display,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum Role {
    GoalPosition,
    GoalVelocity,
    FreePosition,
    FreeVelocity,
}

impl Role {
    fn new(goal: bool, velocity: bool) -> Role {
        match (goal, velocity) {
            (true, false) => Role::GoalPosition,
            (true, true) => Role::GoalVelocity,
            (false, false) => Role::FreePosition,
            (false, true) => Role::FreeVelocity,
        }
    }

    fn is_velocity(self) -> bool {
        matches!(self, Role::GoalVelocity | Role::FreeVelocity)
    }

    /// The same kind with the other goal status.
    fn fallback(self) -> Role {
        match self {
            Role::GoalPosition => Role::FreePosition,
            Role::FreePosition => Role::GoalPosition,
            Role::GoalVelocity => Role::FreeVelocity,
            Role::FreeVelocity => Role::GoalVelocity,
        }
    }
}

/// What normalising and mapping need to know of a robot: its states' roles, the data ranges of
/// states and controls, and its time step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotScales {
    pub roles: Vec<Role>,
    pub state_ranges: Vec<f64>,
    pub control_ranges: Vec<f64>,
    pub dt: f64,
}

impl RobotScales {
    /// Roles from the task and the data ([`roles`]); a state's range as the progress term's
    /// ([`state_ranges`]) but at most one turn, [`STATE_SCALE_CAP`]; a control's range as is.
    pub fn new(task: &Task, data: &Dataset) -> RobotScales {
        let system = data.system();
        let (_, controls) = data.ranges();
        RobotScales {
            roles: roles(task, data),
            state_ranges: state_ranges(data)
                .into_iter()
                .map(|r| r.min(STATE_SCALE_CAP))
                .collect(),
            control_ranges: controls.iter().map(|&r| positive_range(r)).collect(),
            dt: system.dt,
        }
    }
}

/// The states the task's goal set constrains: a threshold score's dimensions, a box score's
/// finitely bounded ones (none for a reward score).
pub fn goal_states(task: &Task, n: usize) -> Vec<bool> {
    let mut goal = vec![false; n];
    match &task.score {
        TaskScore::ThresholdSeconds { dims, .. } => {
            for &i in dims {
                if i < n {
                    goal[i] = true;
                }
            }
        }
        TaskScore::StepsOutsideBox { lower, upper } => {
            for (i, (lo, hi)) in lower.iter().zip(upper).enumerate().take(n) {
                goal[i] = lo.is_finite() || hi.is_finite();
            }
        }
        TaskScore::RewardSum { .. } => {}
    }
    goal
}

/// Each state's role. A state is a velocity when, over the data, it correlates (Pearson, ≥ 0.9)
/// with the finite difference (x_{t+1,j} − x_{t,j})/dt of another state j, at step t (explicit
/// integration) or t + 1 (semi-implicit, as Rapier and MuJoCo step); any other state is a
/// position. This reads the robot's kinematics from its data, so it needs no naming convention.
pub fn roles(task: &Task, data: &Dataset) -> Vec<Role> {
    let n = data.system().n();
    let dt = data.system().dt;
    let goal = goal_states(task, n);
    // Per state, over every step t with a successor: x_t, x_{t+1} and (x_{t+1} − x_t)/dt.
    let (mut now, mut next, mut diff) = (
        vec![Vec::new(); n],
        vec![Vec::new(); n],
        vec![Vec::new(); n],
    );
    for t in data.trajectories() {
        for k in 0..t.len().saturating_sub(1) {
            for i in 0..n {
                let (a, b) = (t.states[k * n + i], t.states[(k + 1) * n + i]);
                now[i].push(a);
                next[i].push(b);
                diff[i].push((b - a) / dt);
            }
        }
    }
    let correlates =
        |x: &[f64], d: &[f64]| pearson(x, d).is_some_and(|c| c >= VELOCITY_CORRELATION);
    (0..n)
        .map(|i| {
            let velocity = (0..n)
                .filter(|&j| j != i)
                .any(|j| correlates(&now[i], &diff[j]) || correlates(&next[i], &diff[j]));
            Role::new(goal[i], velocity)
        })
        .collect()
}

fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len() as f64;
    if a.len() < 3 {
        return None;
    }
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let c = sab / (saa * sbb).sqrt();
    c.is_finite().then_some(c)
}

/// A controller configuration normalised on the robot it was tuned on (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlMember {
    pub name: String,
    /// The benchmark it was tuned on.
    pub benchmark: String,
    /// The benchmark's robot family (its base benchmark: variants share it), for the
    /// leave-one-out rule.
    pub family: String,
    pub roles: Vec<Role>,
    /// Q̃ᵢ = Qᵢ·rᵢ², F̃ᵢ = Fᵢ·rᵢ² per state, R̃ₖ = Rₖ·rₖ² per control.
    pub q: Vec<f64>,
    pub f: Vec<f64>,
    pub r: Vec<f64>,
    pub optimizer: String,
    /// The optimizer's horizon × dt, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_s: Option<f64>,
    /// The optimizer's other hyperparameters, unprefixed.
    #[serde(default)]
    pub params: BTreeMap<String, serde_json::Value>,
    /// Its objective on its own benchmark, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
}

/// A benchmark's robot family: the name up to a variant suffix (`acrobot-urdf-big-link1` →
/// `acrobot-urdf`), given the names of the base benchmarks.
pub fn family<'a>(benchmark: &'a str, bases: &[&'a str]) -> &'a str {
    bases
        .iter()
        .filter(|b| benchmark == **b || benchmark.starts_with(&format!("{b}-")))
        .max_by_key(|b| b.len())
        .copied()
        .unwrap_or(benchmark)
}

impl ControlMember {
    /// Normalises a configuration of `system` (a joint or simulator-planned one: the model part
    /// is left out).
    pub fn normalise(
        name: &str,
        benchmark: &str,
        family: &str,
        config: &Configuration,
        system: &System,
        scales: &RobotScales,
    ) -> Result<ControlMember> {
        let choice = split_config(config, system)?;
        let sq = |w: &[f64], r: &[f64]| w.iter().zip(r).map(|(w, r)| w * r * r).collect();
        let mut params = BTreeMap::new();
        let mut horizon_s = None;
        for (k, v) in choice.optimizer_config.iter() {
            if k == HORIZON {
                horizon_s = v.as_f64().map(|h| h * scales.dt);
            } else {
                params.insert(k.to_string(), v.to_json());
            }
        }
        Ok(ControlMember {
            name: name.into(),
            benchmark: benchmark.into(),
            family: family.into(),
            roles: scales.roles.clone(),
            q: sq(&choice.q, &scales.state_ranges),
            f: sq(&choice.f, &scales.state_ranges),
            r: sq(&choice.r, &scales.control_ranges),
            optimizer: choice.optimizer,
            horizon_s,
            params,
            score: None,
        })
    }

    /// The member as a partial configuration of `space` (cost and optimizer; no model part) on
    /// the robot of `system` and `scales`, with notes on values clamped into the space. Err:
    /// why it does not map.
    pub fn map(
        &self,
        target: &Target,
    ) -> std::result::Result<(serde_json::Value, Vec<String>), String> {
        let Target {
            space,
            system,
            scales,
        } = *target;
        if self.roles.len() != self.q.len() || self.q.len() != self.f.len() {
            return Err(format!(
                "{} roles for {} Q and {} F weights",
                self.roles.len(),
                self.q.len(),
                self.f.len()
            ));
        }
        let by_role = |w: &[f64], role: Role| -> Option<f64> {
            let of = |r: Role| {
                let v: Vec<f64> = self
                    .roles
                    .iter()
                    .zip(w)
                    .filter(|(x, _)| **x == r)
                    .map(|(_, w)| *w)
                    .collect();
                geometric_mean(&v)
            };
            of(role).or_else(|| of(role.fallback()))
        };
        let names = cost_names(system);
        let mut out = serde_json::Map::new();
        let mut notes = Vec::new();
        let mut weights: Vec<(&str, f64)> = Vec::new();
        for (i, &role) in scales.roles.iter().enumerate() {
            let r2 = scales.state_ranges[i] * scales.state_ranges[i];
            let (Some(q), Some(f)) = (by_role(&self.q, role), by_role(&self.f, role)) else {
                return Err(format!(
                    "state `{}` is a {}, and the member (tuned on {}, roles {}) has no {} state",
                    system.state_names[i],
                    role,
                    self.benchmark,
                    self.roles
                        .iter()
                        .map(Role::to_string)
                        .collect::<Vec<_>>()
                        .join(", "),
                    if role.is_velocity() {
                        "velocity"
                    } else {
                        "position"
                    }
                ));
            };
            weights.push((&names.q[i], q / r2));
            weights.push((&names.f[i], f / r2));
        }
        let r = geometric_mean(&self.r).ok_or("the member has no control weights")?;
        for (k, name) in names.r.iter().enumerate() {
            let r2 = scales.control_ranges[k] * scales.control_ranges[k];
            weights.push((name, r / r2));
        }
        // Each weight is clamped on its own. Scaling the member into the bounds as a whole
        // (a quadratic cost's minimiser is the same for c·(Q, F, R)) keeps its ratios, but
        // measured worse on cart-pole (BENCHMARKS.md, "Control tuning from its defaults").
        for (name, w) in weights {
            let (v, note) = clamp(space, name, w)?;
            notes.extend(note);
            out.insert(name.to_string(), v);
        }
        let offered = match space.get(OPTIMIZER).map(|h| h.domain()) {
            Some(Domain::Categorical { choices, .. }) => choices
                .iter()
                .any(|c| c.as_str() == Some(self.optimizer.as_str())),
            _ => false,
        };
        if !offered {
            return Err(format!(
                "its optimizer {} is not among this run's optimizers",
                self.optimizer
            ));
        }
        out.insert(OPTIMIZER.into(), self.optimizer.clone().into());
        let prefixed = |k: &str| format!("{}:{k}", self.optimizer);
        if let Some(h) = self.horizon_s {
            let name = prefixed(HORIZON);
            if let Some(hp) = space.get(&name) {
                // Never shorter than the space's default: a horizon that sufficed on a fast,
                // strongly actuated robot is too short on a slower one, where a longer one
                // costs only solve time (BENCHMARKS.md, "Control tuning from its defaults").
                let steps = (h / scales.dt).round();
                let floor = hp.default_value().as_f64().unwrap_or(0.0);
                if steps < floor {
                    notes.push(format!(
                        "{name} {steps} raised to the space's default {floor}"
                    ));
                }
                let (v, note) = clamp(space, &name, steps.max(floor))?;
                notes.extend(note);
                out.insert(name, v);
            }
        }
        for (k, v) in &self.params {
            let name = prefixed(k);
            if space.get(&name).is_none() {
                continue;
            }
            match v.as_f64() {
                Some(x) if !v.is_boolean() => {
                    let (v, note) = clamp(space, &name, x)?;
                    notes.extend(note);
                    out.insert(name, v);
                }
                _ => {
                    out.insert(name, v.clone());
                }
            }
        }
        Ok((serde_json::Value::Object(out), notes))
    }
}

fn geometric_mean(v: &[f64]) -> Option<f64> {
    if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return None;
    }
    Some((v.iter().map(|x| x.ln()).sum::<f64>() / v.len() as f64).exp())
}

/// `value` clamped into hyperparameter `name`'s bounds (rounded for an integer), with a note
/// when clamped.
fn clamp(
    space: &ConfigSpace,
    name: &str,
    value: f64,
) -> std::result::Result<(serde_json::Value, Option<String>), String> {
    let hp = space
        .get(name)
        .ok_or_else(|| format!("`{name}` is not a hyperparameter of the space"))?;
    let note = |lo: f64, hi: f64| {
        (value < lo || value > hi).then(|| format!("{name} {value:.4} clamped into [{lo}, {hi}]"))
    };
    Ok(match hp.domain() {
        Domain::Float { lower, upper, .. } => {
            (value.clamp(*lower, *upper).into(), note(*lower, *upper))
        }
        Domain::Int { lower, upper, .. } => {
            let (lo, hi) = (*lower as f64, *upper as f64);
            ((value.round().clamp(lo, hi) as i64).into(), note(lo, hi))
        }
        Domain::Ordinal { sequence } => {
            // The nearest number of the sequence.
            let best = sequence
                .iter()
                .filter_map(|v| v.as_f64().map(|x| (v, (x - value).abs())))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(v, _)| v.to_json())
                .ok_or_else(|| format!("`{name}` has no numeric choices"))?;
            (best, None)
        }
        Domain::Categorical { .. } | Domain::Constant { .. } => {
            return Err(format!("`{name}` is not numeric"));
        }
    })
}

/// The robot a member is mapped onto: its joint space (the cost and optimizer part is what
/// mapping fills), its system, and its scales.
#[derive(Clone, Copy)]
pub struct Target<'a> {
    pub space: &'a ConfigSpace,
    pub system: &'a System,
    pub scales: &'a RobotScales,
}

/// A built control portfolio: every candidate member, the greedy order over all benchmarks,
/// and the order built without each robot family (the leave-one-out rule).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlPortfolio {
    pub format: String,
    pub version: u32,
    /// The benchmarks of the matrix's rows.
    pub benchmarks: Vec<String>,
    pub members: Vec<ControlMember>,
    /// Member names in greedy order, built on every benchmark.
    pub order: Vec<String>,
    /// Per robot family: the greedy order built without its benchmarks and their candidates.
    #[serde(default)]
    pub held_out: BTreeMap<String, Vec<String>>,
    /// The greedy build over every benchmark (its matrices and options).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<crate::portfolio::Portfolio>,
}

/// What a control portfolio gives a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ControlStart {
    /// Partial configurations (cost and optimizer), in order.
    pub members: Vec<serde_json::Value>,
    /// Their names.
    pub names: Vec<String>,
    /// Members skipped, clamps, and which order was used.
    pub notes: Vec<String>,
    /// Where the members came from (the file, or the shipped portfolio), for messages; empty
    /// with no warm start.
    pub source: String,
}

impl ControlPortfolio {
    pub fn read(path: &Path) -> Result<ControlPortfolio> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    pub fn is_control_portfolio(json: &serde_json::Value) -> bool {
        json.get("format").and_then(|f| f.as_str()) == Some(CONTROL_PORTFOLIO_FORMAT)
    }

    pub fn from_json_str(text: &str, context: &str) -> Result<ControlPortfolio> {
        let p: ControlPortfolio = serde_json::from_str(text)
            .map_err(|e| Error::invalid(context, "control portfolio", e.to_string()))?;
        if p.format != CONTROL_PORTFOLIO_FORMAT {
            return Err(Error::invalid(
                context,
                "format",
                format!("`{}`, expected `{CONTROL_PORTFOLIO_FORMAT}`", p.format),
            ));
        }
        if p.version != CONTROL_PORTFOLIO_VERSION {
            return Err(Error::invalid(
                context,
                "version",
                format!(
                    "{}, this build reads {CONTROL_PORTFOLIO_VERSION}",
                    p.version
                ),
            ));
        }
        for (k, name) in p
            .order
            .iter()
            .chain(p.held_out.values().flatten())
            .enumerate()
        {
            if !p.members.iter().any(|m| &m.name == name) {
                return Err(Error::invalid(
                    context,
                    format!("order entry {k}"),
                    format!("`{name}` is not a member"),
                ));
            }
        }
        for (i, m) in p.members.iter().enumerate() {
            if m.roles.len() != m.q.len() || m.q.len() != m.f.len() || m.r.is_empty() {
                return Err(Error::invalid(
                    context,
                    format!("member {i} (`{}`)", m.name),
                    format!(
                        "{} roles, {} Q, {} F and {} R weights",
                        m.roles.len(),
                        m.q.len(),
                        m.f.len(),
                        m.r.len()
                    ),
                ));
            }
        }
        Ok(p)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("serialises");
        write_atomic_bytes(path, format!("{text}\n").as_bytes())
    }

    /// The order for `benchmark`: the one built without its family when the portfolio was
    /// built on it (never warm-start a benchmark from itself), else the full order.
    pub fn order_for(&self, benchmark: &str) -> (Vec<&ControlMember>, String) {
        let families: Vec<&str> = self.held_out.keys().map(String::as_str).collect();
        let fam = family(benchmark, &families);
        let built_on_it = self
            .benchmarks
            .iter()
            .any(|b| family(b, &families) == fam || b == benchmark);
        let (names, note) = match self.held_out.get(fam) {
            Some(names) if built_on_it => (
                names,
                format!("the order built without {fam} (leave-one-out)"),
            ),
            _ if built_on_it => {
                return (
                    Vec::new(),
                    format!(
                        "the portfolio was built on {benchmark} and has no order without it: \
                         no member used"
                    ),
                )
            }
            _ => (&self.order, "the full order".to_string()),
        };
        let members = names
            .iter()
            .filter_map(|n| self.members.iter().find(|m| &m.name == n))
            .filter(|m| m.family != fam && m.benchmark != benchmark)
            .collect();
        (members, note)
    }

    /// The first `size` members of [`order_for`](Self::order_for) that map onto `space`;
    /// members that do not map are skipped with a note, or refused when `strict`.
    pub fn start(
        &self,
        context: &str,
        benchmark: &str,
        target: &Target,
        size: usize,
        strict: bool,
    ) -> Result<ControlStart> {
        let (members, note) = self.order_for(benchmark);
        let mut start = ControlStart {
            notes: vec![format!("control portfolio: {note}")],
            source: context.to_string(),
            ..ControlStart::default()
        };
        for m in members {
            if start.members.len() >= size {
                break;
            }
            match m.map(target) {
                Ok((config, clamps)) => {
                    start.notes.extend(
                        clamps
                            .into_iter()
                            .map(|c| format!("member `{}`: {c}", m.name)),
                    );
                    start.members.push(config);
                    start.names.push(m.name.clone());
                }
                Err(why) if strict => {
                    return Err(Error::invalid(
                        context,
                        format!("member `{}`", m.name),
                        format!("does not map onto {benchmark}: {why}"),
                    ))
                }
                Err(why) => start.notes.push(format!(
                    "member `{}` skipped: it does not map onto {benchmark}: {why}",
                    m.name
                )),
            }
        }
        Ok(start)
    }
}

/// Where a control run's initial design comes from (`--warm-start`).
#[derive(Clone, Debug, PartialEq)]
pub enum WarmStartSource {
    /// The shipped control portfolio, in the order built without the run's benchmark.
    Default,
    /// No warm start: the `--init` design (the reference's protocol).
    None,
    /// A control portfolio, a model-style portfolio of joint configurations, or a JSON array
    /// of (partial) joint configurations.
    File(PathBuf),
}

impl WarmStartSource {
    pub fn parse(s: &str) -> WarmStartSource {
        match s {
            "default" => WarmStartSource::Default,
            "none" => WarmStartSource::None,
            path => WarmStartSource::File(PathBuf::from(path)),
        }
    }
}

/// The warm start of a run on `benchmark` with `data`: control portfolio members mapped onto
/// the benchmark's robot (the first `size` that map; see [`ControlPortfolio::start`]), or a
/// file's joint configurations as they are.
#[allow(clippy::too_many_arguments)]
pub fn resolve_warm_start(
    source: &WarmStartSource,
    benchmark: &str,
    registry: &Registry,
    data: &Dataset,
    optimizers: &[String],
    size: usize,
    strict: bool,
) -> Result<ControlStart> {
    let (portfolio, context) = match source {
        WarmStartSource::None => return Ok(ControlStart::default()),
        WarmStartSource::Default => (default_control_portfolio()?, SHIPPED.to_string()),
        WarmStartSource::File(path) => {
            let context = path.display().to_string();
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            let json: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| Error::invalid(&context, "warm start", e.to_string()))?;
            if !ControlPortfolio::is_control_portfolio(&json) {
                let members = warm_start_members(&text, path)?;
                return Ok(ControlStart {
                    names: (0..members.len()).map(|i| format!("member {i}")).collect(),
                    members,
                    notes: Vec::new(),
                    source: context,
                });
            }
            (ControlPortfolio::from_json_str(&text, &context)?, context)
        }
    };
    let bench = registry.benchmark(benchmark)?;
    let task = bench.task();
    let system = data.system();
    let optimizers = select_optimizers(registry, optimizers)?;
    let space = control_space_with(
        ModelPart::Simulator,
        system,
        &optimizers,
        &Transformers::default(),
        &task_goal(&task, system.n()),
    )?;
    let scales = RobotScales::new(&task, data);
    let target = Target {
        space: &space,
        system,
        scales: &scales,
    };
    portfolio.start(&context, benchmark, &target, size, strict)
}

/// How messages name the shipped control portfolio.
const SHIPPED: &str = "the shipped control portfolio";

/// The shipped control portfolio (`portfolios/control/portfolio.json`), built by `mpcfolio
/// meta control` without cart-pole (BENCHMARKS.md, "Control tuning from its defaults").
pub const DEFAULT_CONTROL_PORTFOLIO: &str =
    include_str!("../../../../portfolios/control/portfolio.json");

pub fn default_control_portfolio() -> Result<ControlPortfolio> {
    ControlPortfolio::from_json_str(DEFAULT_CONTROL_PORTFOLIO, SHIPPED)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::data::{Provenance, Trajectory};

    /// Euler double integrator (x, v) beside a state that is noise: x′ = v is exact.
    fn robot(dt: f64) -> (System, Dataset) {
        let system = System::new(&["x", "v", "noise"], &["u"], dt).unwrap();
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let trajs = (0..4)
            .map(|_| {
                let (mut x, mut v) = (next(), next());
                let (mut states, mut controls) = (Vec::new(), Vec::new());
                for _ in 0..60 {
                    let u = 10.0 * next();
                    states.extend([x, v, 3.0 * next()]);
                    controls.push(u);
                    x += dt * v;
                    v += dt * u;
                }
                Trajectory::new(&system, states, controls).unwrap()
            })
            .collect();
        let data = Dataset::new(system.clone(), trajs, Provenance::default()).unwrap();
        (system, data)
    }

    fn threshold(dims: Vec<usize>) -> Task {
        Task {
            initial_state: vec![1.0, 0.0, 0.0],
            steps: 10,
            score: TaskScore::ThresholdSeconds {
                goal: vec![0.0; dims.len()],
                dims,
                threshold: 0.1,
            },
        }
    }

    /// The cost and an iLQR-like optimizer with a horizon, as the joint space names them.
    fn space(system: &System) -> ConfigSpace {
        let names = cost_names(system);
        let mut b = ConfigSpace::builder();
        for n in names.q.iter().chain(&names.f).chain(&names.r) {
            b.add(weight(n));
        }
        b.add(Hyperparameter::categorical(OPTIMIZER, ["iLQR"]))
            .add(Hyperparameter::int("iLQR:horizon", 5, 25).default(20))
            .build()
            .unwrap()
    }

    #[test]
    fn roles_read_velocities_from_the_data_and_goals_from_the_task() {
        let (_, data) = robot(0.05);
        assert_eq!(
            roles(&threshold(vec![0]), &data),
            [Role::GoalPosition, Role::FreeVelocity, Role::FreePosition]
        );
        assert_eq!(
            roles(&threshold(vec![1, 2]), &data),
            [Role::FreePosition, Role::GoalVelocity, Role::GoalPosition]
        );
    }

    #[test]
    fn a_member_maps_back_onto_its_own_robot_and_by_role_onto_another() {
        let (system, data) = robot(0.05);
        let task = threshold(vec![0]);
        let scales = RobotScales::new(&task, &data);
        let space = space(&system);
        let config = space
            .complete_from_json(
                &serde_json::json!({"x_Q": 20.0, "v_Q": 0.5, "noise_Q": 2.0, "x_F": 3.0,
                    "v_F": 1.0, "noise_F": 1.0, "u_R": 0.02, "optimizer": "iLQR",
                    "iLQR:horizon": 20}),
                false,
            )
            .unwrap();
        let m = ControlMember::normalise("m", "b", "b", &config, &system, &scales).unwrap();
        let r = &scales.state_ranges;
        assert!((m.q[0] - 20.0 * r[0] * r[0]).abs() < 1e-9);
        assert!((m.horizon_s.unwrap() - 1.0).abs() < 1e-12);
        let (json, notes) = m
            .map(&Target {
                space: &space,
                system: &system,
                scales: &scales,
            })
            .unwrap();
        assert!(notes.is_empty(), "{notes:?}");
        let back = space.complete_from_json(&json, false).unwrap();
        for name in ["x_Q", "v_Q", "noise_Q", "x_F", "u_R"] {
            let (a, b) = (back.get(name).unwrap(), config.get(name).unwrap());
            assert!(
                (a.as_f64().unwrap() / b.as_f64().unwrap() - 1.0).abs() < 1e-9,
                "{name}"
            );
        }
        assert_eq!(back.get("iLQR:horizon"), config.get("iLQR:horizon"));

        // On a robot at dt 0.1 whose goal is the noise state: each state takes the member's
        // weight of its role (noise ← x, x ← noise, v ← v), over its own squared range; the
        // horizon's 1 s is 10 steps there, raised to the space's default 20 with a note.
        let (system2, data2) = robot(0.1);
        let task2 = threshold(vec![2]);
        let scales2 = RobotScales::new(&task2, &data2);
        let (json2, notes2) = m
            .map(&Target {
                space: &space,
                system: &system2,
                scales: &scales2,
            })
            .unwrap();
        let r2 = &scales2.state_ranges;
        let q = |k: &str| json2[k].as_f64().unwrap();
        assert!((q("noise_Q") - m.q[0] / (r2[2] * r2[2])).abs() < 1e-9 * q("noise_Q"));
        assert!((q("x_Q") - m.q[2] / (r2[0] * r2[0])).abs() < 1e-9 * q("x_Q"));
        assert!((q("v_Q") - m.q[1] / (r2[1] * r2[1])).abs() < 1e-9 * q("v_Q"));
        assert_eq!(json2["iLQR:horizon"], 20);
        assert!(
            notes2.iter().any(|n| n.contains("iLQR:horizon 10 raised")),
            "{notes2:?}"
        );
        // At dt 0.025 the same second is 40 steps, clamped to the bound 25.
        let (system4, data4) = robot(0.025);
        let (json4, _) = m
            .map(&Target {
                space: &space,
                system: &system4,
                scales: &RobotScales::new(&task2, &data4),
            })
            .unwrap();
        assert_eq!(json4["iLQR:horizon"], 25);

        // Weights beyond the bounds are clamped, and the clamp is reported.
        let mut big = m.clone();
        big.q[0] *= 1e6;
        let (json3, notes3) = big
            .map(&Target {
                space: &space,
                system: &system,
                scales: &scales,
            })
            .unwrap();
        assert_eq!(json3["x_Q"], 1e4);
        assert!(
            notes3
                .iter()
                .any(|n| n.contains("x_Q") && n.contains("clamped")),
            "{notes3:?}"
        );

        // A member with no velocity does not map onto a robot with one.
        let mut no_velocity = m.clone();
        no_velocity.roles = vec![Role::GoalPosition, Role::FreePosition, Role::FreePosition];
        let why = no_velocity
            .map(&Target {
                space: &space,
                system: &system,
                scales: &scales,
            })
            .unwrap_err();
        assert!(why.contains("state `v` is a free-velocity"), "{why}");

        // In a portfolio: skipped with a note, or refused when strict.
        let portfolio = ControlPortfolio {
            format: CONTROL_PORTFOLIO_FORMAT.into(),
            version: CONTROL_PORTFOLIO_VERSION,
            benchmarks: vec!["b".into()],
            members: vec![no_velocity.clone(), {
                let mut good = m.clone();
                good.name = "good".into();
                good
            }],
            order: vec!["m".into(), "good".into()],
            held_out: BTreeMap::from([("b".to_string(), Vec::new())]),
            build: None,
        };
        let target = Target {
            space: &space,
            system: &system,
            scales: &scales,
        };
        let start = portfolio
            .start("p.json", "other", &target, 8, false)
            .unwrap();
        assert_eq!(start.names, ["good"]);
        assert!(
            start.notes.iter().any(|n| n.contains("member `m` skipped")),
            "{:?}",
            start.notes
        );
        let err = portfolio
            .start("p.json", "other", &target, 8, true)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("p.json") && err.contains("member `m`"),
            "{err}"
        );
        // Never a benchmark's own family: built on `b`, its held-out order is empty.
        let own = portfolio
            .start("p.json", "b-variant", &target, 8, false)
            .unwrap();
        assert!(own.members.is_empty(), "{:?}", own.names);
    }

    #[test]
    fn families_take_the_longest_base() {
        let bases = ["acrobot-urdf", "cartpole-urdf", "cartpole-swingup"];
        assert_eq!(family("acrobot-urdf-big-link1", &bases), "acrobot-urdf");
        assert_eq!(family("acrobot-urdf", &bases), "acrobot-urdf");
        assert_eq!(family("cartpole-swingup-v2", &bases), "cartpole-swingup");
        assert_eq!(family("pendulum-swingup", &bases), "pendulum-swingup");
    }

    #[test]
    fn geometric_means_refuse_nonpositive_weights() {
        assert!((geometric_mean(&[1.0, 100.0]).unwrap() - 10.0).abs() < 1e-12);
        assert_eq!(geometric_mean(&[]), None);
        assert_eq!(geometric_mean(&[1.0, 0.0]), None);
    }
}

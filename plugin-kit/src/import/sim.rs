use super::*;

// ---- simulators ----

pub struct DynSimulatorClass {
    ffi: FfiSimulatorClassBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    space: ConfigSpace,
}

impl DynSimulatorClass {
    pub fn new(ffi: FfiSimulatorClassBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "simulator";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        Ok(DynSimulatorClass {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            space: space(&origin, kind, &name, &info)?,
            name,
            ffi,
            origin,
        })
    }
}

impl SimulatorClass for DynSimulatorClass {
    class_metadata!();
    fn open(&self, path: &Path, config: &Configuration) -> Result<Arc<dyn Simulator>> {
        let path_text = path.to_string_lossy();
        let config = config_text(config);
        let ffi = self.origin.call(
            || format!("simulator `{}` open {}", self.name, path.display()),
            self.ffi
                .open(RStr::from_str(&path_text), RStr::from_str(&config)),
        )?;
        Ok(Arc::new(DynSimulator::new(ffi, self.origin.clone())?))
    }
}

pub struct DynSimulator {
    ffi: FfiSimulatorBox,
    origin: Arc<Origin>,
    name: String,
    pub(super) system: System,
    bounds: Vec<(f64, f64)>,
}

impl DynSimulator {
    pub fn new(ffi: FfiSimulatorBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "simulator";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = text_field(&origin, kind, &info, "name")?;
        let what = format!("simulator `{name}` info");
        let system: System = info
            .get("system")
            .ok_or_else(|| "field `system` is missing".to_string())
            .and_then(|s| from_json("field `system`", s))
            .map_err(|e| origin.error(&what, e))?;
        let bounds: Vec<(f64, f64)> = info
            .get("control_bounds")
            .ok_or_else(|| "field `control_bounds` is missing".to_string())
            .and_then(|b| from_json("field `control_bounds`", b))
            .map_err(|e| origin.error(&what, e))?;
        if bounds.len() != system.m() {
            return Err(origin.error(
                format!("{what}: control_bounds"),
                format!(
                    "{} (lower, upper) pairs for {} controls",
                    bounds.len(),
                    system.m()
                ),
            ));
        }
        if let Some(i) = bounds
            .iter()
            .position(|(lo, hi)| lo.is_nan() || hi.is_nan() || lo > hi)
        {
            return Err(origin.error(
                format!("{what}: control_bounds[{i}]"),
                format!("{:?} is not an interval", bounds[i]),
            ));
        }
        Ok(DynSimulator {
            ffi,
            origin,
            name,
            system,
            bounds,
        })
    }
}

impl Simulator for DynSimulator {
    fn name(&self) -> &str {
        &self.name
    }
    fn system(&self) -> &System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn session(&self) -> Result<Box<dyn SimSession + '_>> {
        let ffi = self.origin.call(
            || format!("simulator `{}` session", self.name),
            self.ffi.session(),
        )?;
        Ok(Box::new(DynSession {
            ffi,
            origin: self.origin.clone(),
            n: self.system.n(),
        }))
    }
}

struct DynSession {
    ffi: FfiSessionBox,
    origin: Arc<Origin>,
    n: usize,
}

impl SimSession for DynSession {
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus {
        if x_next.len() != self.n {
            return StepStatus::Unstable(format!(
                "{} next-state entries for {} states",
                x_next.len(),
                self.n
            ));
        }
        match self
            .ffi
            .step(x.into(), u.into(), RSliceMut::from_mut_slice(x_next))
        {
            RResult::ROk(status) => match status.into_option() {
                None => StepStatus::Ok,
                Some(why) => StepStatus::Unstable(why.into_string()),
            },
            RResult::RErr(e) => {
                StepStatus::Unstable(format!("{}: simulator step: {e}", self.origin.label))
            }
        }
    }
}

use super::*;

// ---- costs ----

struct DynCost {
    ffi: FfiCostBox,
    origin: Arc<Origin>,
    n: usize,
    m: usize,
    quadratic: Option<QuadraticCost>,
}

impl DynCost {
    fn value(&self, what: &str, r: FfiResult<f64>) -> f64 {
        match r {
            RResult::ROk(v) => v,
            RResult::RErr(e) => {
                self.origin.warn(&format!("cost {what}"), &e);
                f64::NAN
            }
        }
    }

    fn differentiable(&self, what: &str, r: FfiResult<bool>) -> bool {
        match r {
            RResult::ROk(v) => v,
            RResult::RErr(e) => {
                self.origin.warn(&format!("cost {what}"), &e);
                false
            }
        }
    }
}

impl Cost for DynCost {
    fn n(&self) -> usize {
        self.n
    }
    fn m(&self) -> usize {
        self.m
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        self.value("stage", self.ffi.stage(x.into(), u.into()))
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        self.value("terminal", self.ffi.terminal(x.into()))
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        let r = self.ffi.stage_derivatives(
            x.into(),
            u.into(),
            RSliceMut::from_mut_slice(&mut d.lx),
            RSliceMut::from_mut_slice(&mut d.lu),
            RSliceMut::from_mut_slice(&mut d.lxx),
            RSliceMut::from_mut_slice(&mut d.luu),
            RSliceMut::from_mut_slice(&mut d.lux),
        );
        self.differentiable("stage_derivatives", r)
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        let r = self.ffi.terminal_derivatives(
            x.into(),
            RSliceMut::from_mut_slice(&mut d.lx),
            RSliceMut::from_mut_slice(&mut d.lxx),
        );
        self.differentiable("terminal_derivatives", r)
    }
    fn as_quadratic(&self) -> Option<&QuadraticCost> {
        self.quadratic.as_ref()
    }
}

pub fn import_ocp(ocp: FfiOcp, origin: &Arc<Origin>) -> Result<Ocp> {
    let dims = origin.call(|| "cost dims".into(), ocp.cost.dims())?;
    let [n, m] = dims[..] else {
        return Err(origin.error(
            "cost dims",
            format!("{} values, expected [n, m]", dims.len()),
        ));
    };
    let quadratic = origin
        .call(|| "cost quadratic".into(), ocp.cost.quadratic())?
        .into_option()
        .map(|q| QuadraticCost {
            q: q.q.into_vec(),
            r: q.r.into_vec(),
            f: q.f.into_vec(),
            goal: q.goal.into_vec(),
        });
    let cost = DynCost {
        ffi: ocp.cost,
        origin: origin.clone(),
        n: n as usize,
        m: m as usize,
        quadratic,
    };
    let pairs = |what: &str, flat: &[f64]| {
        if !flat.len().is_multiple_of(2) {
            return Err(origin.error(
                what,
                format!(
                    "{} values is not a list of (lower, upper) pairs",
                    flat.len()
                ),
            ));
        }
        Ok(bounds_from_flat(flat))
    };
    let control_bounds = pairs("OCP control bounds", &ocp.control_bounds)?;
    let state_bounds = match ocp.state_bounds.into_option() {
        Some(b) => Some(pairs("OCP state bounds", &b)?),
        None => None,
    };
    Ocp::new(Arc::new(cost), control_bounds, state_bounds, ocp.dt)
        .map_err(|e| e.in_file(&origin.label))
}

// ---- optimizers and controllers ----

pub struct DynOptimizer {
    ffi: FfiOptimizerBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    space: ConfigSpace,
    needs: OptimizerNeeds,
}

impl DynOptimizer {
    pub fn new(ffi: FfiOptimizerBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "optimizer";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        let what = format!("optimizer `{name}` info");
        let need =
            |f: &str| bool_field(&what, &info, "needs", f).map_err(|e| origin.error(&what, e));
        let needs = OptimizerNeeds {
            linear_model: need("linear_model")?,
            quadratic_cost: need("quadratic_cost")?,
            differentiable_cost: need("differentiable_cost")?,
            handles_state_bounds: need("handles_state_bounds")?,
        };
        Ok(DynOptimizer {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            space: space(&origin, kind, &name, &info)?,
            name,
            needs,
            ffi,
            origin,
        })
    }
}

impl OptimizerClass for DynOptimizer {
    class_metadata!();
    fn needs(&self) -> OptimizerNeeds {
        self.needs
    }

    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        seed: u64,
    ) -> Result<Box<dyn Controller>> {
        let m = ocp.control_bounds.len();
        let config = config_text(config);
        let ffi = self.origin.call(
            || format!("optimizer `{}` build", self.name),
            self.ffi.build(
                RStr::from_str(&config),
                export_model(model),
                export_ocp(&ocp),
                seed,
            ),
        )?;
        Ok(Box::new(DynController {
            ffi,
            origin: self.origin.clone(),
            label: format!("controller of optimizer `{}`", self.name),
            m,
        }))
    }
}

struct DynController {
    ffi: FfiControllerBox,
    origin: Arc<Origin>,
    label: String,
    m: usize,
}

impl Controller for DynController {
    fn reset(&mut self) {
        if let RResult::RErr(e) = self.ffi.reset() {
            self.origin.warn(&format!("{} reset", self.label), &e);
        }
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let failed = |why: String| ControlStep {
            status: SolveStatus::Failed(why),
            iterations: 0,
        };
        if u.len() != self.m {
            return failed(format!(
                "{} controls asked of a controller of {}",
                u.len(),
                self.m
            ));
        }
        match self.ffi.control(z.into(), RSliceMut::from_mut_slice(u)) {
            RResult::ROk(step) => ControlStep {
                status: match step.status {
                    0 => SolveStatus::Solved,
                    1 => SolveStatus::Fallback(step.message.into_string()),
                    2 => SolveStatus::Failed(step.message.into_string()),
                    other => SolveStatus::Failed(format!(
                        "{}: {}: unknown solve status {other}",
                        self.origin.label, self.label
                    )),
                },
                iterations: step.iterations as usize,
            },
            RResult::RErr(e) => failed(format!(
                "{}: {} control: {e}",
                self.origin.label, self.label
            )),
        }
    }
}

use super::*;

// ---- model classes and models ----

pub struct DynModelClass {
    ffi: FfiModelClassBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    space: ConfigSpace,
    capabilities: ModelCapabilities,
}

impl DynModelClass {
    pub fn new(ffi: FfiModelClassBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "model class";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        let what = format!("model class `{name}` info");
        let cap = |f: &str| {
            bool_field(&what, &info, "capabilities", f).map_err(|e| origin.error(&what, e))
        };
        let capabilities = ModelCapabilities {
            analytic_jacobians: cap("analytic_jacobians")?,
            linear: cap("linear")?,
            history: cap("history")?,
        };
        Ok(DynModelClass {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            space: space(&origin, kind, &name, &info)?,
            name,
            capabilities,
            ffi,
            origin,
        })
    }

    fn model(&self, ffi: FfiModelBox, system: &System) -> Result<Box<dyn Model>> {
        let model = DynModel::new(
            ffi,
            self.origin.clone(),
            &format!("model of class `{}`", self.name),
        )?;
        if model.system() != system {
            return Err(self.origin.error(
                format!("model class `{}`", self.name),
                "the fitted model's system differs from the data's",
            ));
        }
        Ok(Box::new(model))
    }
}

impl ModelClass for DynModelClass {
    class_metadata!();
    fn capabilities(&self) -> ModelCapabilities {
        self.capabilities
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, seed: u64) -> Result<Box<dyn Model>> {
        let data = dataset_to_ffi(train).map_err(|e| self.origin.error("fit", e))?;
        let config = config_text(config);
        let ffi = self.origin.call(
            || format!("model class `{}` fit", self.name),
            self.ffi.fit(&data, RStr::from_str(&config), seed),
        )?;
        self.model(ffi, train.system())
    }

    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let system_text =
            serde_json::to_string(system).map_err(|e| self.origin.error("load", e.to_string()))?;
        let (config, parameters) = (config_text(config), parameters.to_string());
        let ffi = self.origin.call(
            || format!("model class `{}` load", self.name),
            self.ffi.load(
                RStr::from_str(&system_text),
                RStr::from_str(&config),
                RStr::from_str(&parameters),
            ),
        )?;
        self.model(ffi, system)
    }
}

pub struct DynModel {
    ffi: FfiModelBox,
    origin: Arc<Origin>,
    label: String,
    system: System,
    state_dim: usize,
    history: usize,
}

impl DynModel {
    /// A call that cannot return its error (a prediction): one warning naming the plugin's file,
    /// and NaN outputs, which the tuner records as a failed trial.
    fn nan_on_error(&self, call: &str, r: FfiResult<()>, out: &mut [f64]) {
        if let RResult::RErr(e) = r {
            self.origin.warn(&format!("{} {call}", self.label), &e);
            out.fill(f64::NAN);
        }
    }

    /// The plugin's scratch lengths for a batch of `rows` and for Jacobians; on an error, one
    /// warning and none (the call that follows then fails with its own message).
    fn workspace_lens(&self, rows: usize) -> (usize, usize) {
        match self.ffi.workspace_lens(rows as u64) {
            RResult::ROk(t) => (t.0 as usize, t.1 as usize),
            RResult::RErr(e) => {
                self.origin
                    .warn(&format!("{} workspace_lens", self.label), &e);
                (0, 0)
            }
        }
    }

    pub fn new(ffi: FfiModelBox, origin: Arc<Origin>, label: &str) -> Result<Self> {
        let info = info_json(&origin, label, ffi.info())?;
        let what = format!("{label} info");
        let system: System = info
            .get("system")
            .ok_or_else(|| "field `system` is missing".to_string())
            .and_then(|s| from_json("field `system`", s))
            .map_err(|e| origin.error(&what, e))?;
        let count = |f: &str| {
            info.get(f)
                .and_then(|v| v.as_u64())
                .map(|v| v as usize)
                .ok_or_else(|| {
                    origin.error(&what, format!("field `{f}` is missing or not a count"))
                })
        };
        let (state_dim, history) = (count("state_dim")?, count("history")?);
        if state_dim < system.n() || history == 0 {
            return Err(origin.error(
                &what,
                format!(
                    "state_dim {state_dim} for {} observed states, history {history}: the model \
                     state must start with the observation and history be at least 1",
                    system.n()
                ),
            ));
        }
        Ok(DynModel {
            ffi,
            origin,
            label: label.to_string(),
            system,
            state_dim,
            history,
        })
    }
}

impl Model for DynModel {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        self.state_dim
    }
    fn history(&self) -> usize {
        self.history
    }

    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        // Only the rows the state summarises cross: t+1−history..=t.
        let (n, m) = (self.system.n(), self.system.m());
        let first = (t + 1).saturating_sub(self.history);
        let r = self.ffi.state_at(
            RSlice::from_slice(&traj.states[first * n..(t + 1) * n]),
            RSlice::from_slice(&traj.controls[first * m..(t + 1) * m]),
            (t - first) as u64,
            RSliceMut::from_mut_slice(out),
        );
        self.nan_on_error("state_at", r, out);
    }

    fn workspace_len(&self, rows: usize) -> usize {
        self.workspace_lens(rows).0
    }

    fn jacobians_workspace_len(&self) -> usize {
        self.workspace_lens(1).1
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        let r = self.ffi.predict_with(
            RSlice::from_slice(states),
            RSlice::from_slice(controls),
            RSliceMut::from_mut_slice(out),
            RSliceMut::from_mut_slice(work),
        );
        self.nan_on_error("predict_with", r, out);
    }

    fn predict_with_f32(
        &self,
        states: &[f64],
        controls: &[f64],
        out: &mut [f64],
        work: &mut [f64],
    ) {
        let r = self.ffi.predict_with_f32(
            RSlice::from_slice(states),
            RSlice::from_slice(controls),
            RSliceMut::from_mut_slice(out),
            RSliceMut::from_mut_slice(work),
        );
        self.nan_on_error("predict_with_f32", r, out);
    }

    fn parameters(&self) -> serde_json::Value {
        let parsed = match self.ffi.parameters() {
            RResult::ROk(text) => parse_json("parameters", &text),
            RResult::RErr(e) => Err(e.into_string()),
        };
        parsed.unwrap_or_else(|e| {
            self.origin.warn(&format!("{} parameters", self.label), &e);
            serde_json::Value::Null
        })
    }

    fn linear_form(&self) -> Option<LinearForm> {
        let (d, m) = (self.state_dim, self.system.m());
        let form = match self.ffi.linear_form() {
            RResult::ROk(f) => f.into_option()?,
            RResult::RErr(e) => {
                self.origin.warn(&format!("{} linear_form", self.label), &e);
                return None;
            }
        };
        if form.a.len() != d * d || form.b.len() != d * m || form.c.len() != d {
            let message = format!(
                "A, B, c have {}, {}, {} values; expected {}, {}, {d}",
                form.a.len(),
                form.b.len(),
                form.c.len(),
                d * d,
                d * m
            );
            self.origin
                .warn(&format!("{} linear_form", self.label), &message);
            return None;
        }
        Some(LinearForm {
            a: form.a.into_vec(),
            b: form.b.into_vec(),
            c: form.c.into_vec(),
        })
    }

    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        let r = self.ffi.jacobians_with(
            RSlice::from_slice(state),
            RSlice::from_slice(control),
            RSliceMut::from_mut_slice(next),
            RSliceMut::from_mut_slice(a),
            RSliceMut::from_mut_slice(b),
            RSliceMut::from_mut_slice(work),
        );
        if let RResult::RErr(e) = r {
            self.origin.warn(&format!("{} jacobians", self.label), &e);
            for s in [next, a, b] {
                s.fill(f64::NAN);
            }
        }
    }
}

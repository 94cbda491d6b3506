//! `mpcfolio._mpcfolio`, the Rust half of the Python package: datasets, models, controllers,
//! ask/tell BO, the simulators behind the Gymnasium environments, and the command line run
//! in-process. The pure-Python half (python/mpcfolio) gives it its Pythonic shape.
//!
//! Arrays cross as NumPy float64, C-contiguous (the Python half makes them so, copying only
//! when the caller's layout is another); results are built in Rust and handed over without
//! a copy. Long calls release the GIL.

use mpcfolio_core::bo::optimizer::{BoOptimizer, InitialDesign, Settings, Status};
use mpcfolio_core::control::closed_loop::model_state_of_history;
use mpcfolio_core::control::controller_file::{controller_path, BuiltController, ControllerFile};
use mpcfolio_core::control::{Task, TaskScore};
use mpcfolio_core::data::{self, Dataset, Provenance, System, Trajectory};
use mpcfolio_core::plugin::{Benchmark, Model, Registry, SimSession, StepReward, StepStatus};
use mpcfolio_core::space::{ConfigSpace, Configuration};
use mpcfolio_core::tune::evaluate::{self, Protocol};
use mpcfolio_core::tune::model_file::{model_path, ModelFile};
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

pyo3::create_exception!(
    mpcfolio,
    Error,
    PyException,
    "An mpcfolio error: the CLI's message."
);
pyo3::create_exception!(
    mpcfolio,
    DataError,
    Error,
    "Bad data: a dataset, a split or a file."
);
pyo3::create_exception!(
    mpcfolio,
    SpaceError,
    Error,
    "Bad configuration space or configuration."
);
pyo3::create_exception!(
    mpcfolio,
    PluginError,
    Error,
    "An unknown or broken plugin: model class, optimizer, benchmark, simulator or library."
);

/// The core's error as the Python exception of its kind. The core has one kind for every bad
/// input (`Invalid`); what it is about is in its context, which names the file or the thing.
fn to_py(e: mpcfolio_core::Error) -> PyErr {
    use mpcfolio_core::Error as E;
    let message = e.to_string();
    match &e {
        E::Interrupted { .. } => PyKeyboardInterrupt::new_err(message),
        E::Io { .. } => DataError::new_err(message),
        E::Invalid { context, field, .. } | E::NothingSucceeded { context, field, .. } => {
            match kind_of(context, field) {
                Kind::Data => DataError::new_err(message),
                Kind::Space => SpaceError::new_err(message),
                Kind::Plugin => PluginError::new_err(message),
                Kind::Other => Error::new_err(message),
            }
        }
    }
}

enum Kind {
    Data,
    Space,
    Plugin,
    Other,
}

fn kind_of(context: &str, field: &str) -> Kind {
    let c = context.to_ascii_lowercase();
    let has = |words: &[&str]| words.iter().any(|w| c.contains(w));
    // A file's errors name the file: its kind, not the words of its path, decides.
    if c.contains(".npz") {
        return Kind::Data;
    }
    if has(&[
        "plugin",
        "model class",
        "optimizer",
        "benchmark",
        "simulator",
    ]) || field == "class_version"
    {
        Kind::Plugin
    } else if has(&["configuration", "space", "--config"]) {
        Kind::Space
    } else if has(&[
        "dataset",
        "trajector",
        "system",
        "split",
        "bootstrap",
        "cross-validation",
        "evaluation",
        ".npz",
    ]) {
        Kind::Data
    } else {
        Kind::Other
    }
}

fn invalid(context: &str, field: &str, message: impl Into<String>) -> PyErr {
    to_py(mpcfolio_core::Error::invalid(context, field, message))
}

/// The registry of this process, built once (plugin libraries load once per process).
fn registry() -> PyResult<&'static Registry> {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    if let Some(r) = REGISTRY.get() {
        return Ok(r);
    }
    let built = mpcfolio::registry().map_err(to_py)?;
    Ok(REGISTRY.get_or_init(|| built))
}

/// A JSON value as the Python object `json.loads` makes of it.
fn to_python<'py>(py: Python<'py>, value: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A Python object (dicts, lists, numbers, strings) as JSON, through `json.dumps`.
fn from_python(value: &Bound<'_, PyAny>) -> PyResult<serde_json::Value> {
    let text: String = value
        .py()
        .import("json")?
        .call_method1("dumps", (value,))?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| PyValueError::new_err(e.to_string()))
}

fn matrix<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    values: Vec<f64>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((rows, cols), values)
        .expect("rows × cols values")
        .into_pyarray(py)
}

fn contiguous<'a>(array: &'a PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    array
        .as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what}: a C-contiguous float64 array")))
}

// ---------------------------------------------------------------------------------------------
// The command line.

/// Sets the program and leading arguments that start this package's worker processes.
#[pyfunction]
fn set_self_command(command: Vec<String>) -> bool {
    mpcfolio::set_self_command(command.into_iter().map(OsString::from).collect())
}

/// Runs one command as `mpcfolio ARGS...` does, in this process, without the GIL. Ctrl-C
/// (SIGINT) stops a tuning run's waits: KeyboardInterrupt, with its finished trials on disk.
///
/// The command runs on a thread of its own while this one asks Python, every 100 ms, whether
/// a signal came (`check_signals`): Python's own handler stays in charge of SIGINT, as a
/// notebook kernel needs (it re-installs its handler around every cell).
#[pyfunction]
fn run(py: Python<'_>, args: Vec<String>) -> PyResult<()> {
    use std::sync::atomic::Ordering;
    use std::time::Duration;
    let flag = mpcfolio::interrupt_flag();
    flag.store(0, Ordering::Relaxed);
    let (done, mut finished) = std::sync::mpsc::channel();
    let command = std::thread::Builder::new()
        .name("mpcfolio-command".into())
        .spawn(move || {
            let _ = done.send(mpcfolio::run_command(args));
        })
        .map_err(|e| Error::new_err(format!("a thread for the command: {e}")))?;
    let mut wait = |timeout: Option<Duration>| {
        // Unique: a receiver is not shared between threads.
        let finished = &mut finished;
        py.detach(move || match timeout {
            Some(t) => finished.recv_timeout(t).ok(),
            None => finished.recv().ok(),
        })
    };
    let result = loop {
        if let Some(result) = wait(Some(Duration::from_millis(100))) {
            break result;
        }
        if let Err(interrupt) = py.check_signals() {
            // The command's waits end at the flag; its finished trials stay on disk.
            flag.store(signal_hook::consts::SIGINT as usize, Ordering::Relaxed);
            let _ = wait(None);
            let _ = command.join();
            return Err(interrupt);
        }
    };
    let _ = command.join();
    result.map_err(to_py)
}

/// The whole command line (`python -m mpcfolio`): argv with the program name; the exit code.
#[pyfunction]
fn main(py: Python<'_>, argv: Vec<String>) -> u8 {
    py.detach(|| mpcfolio::main_with_args(argv.into_iter().map(OsString::from).collect()))
}

// ---------------------------------------------------------------------------------------------
// Plugins.

/// Adds a directory of plugin libraries (or one library); before the first use of plugins.
#[pyfunction]
fn load_plugins(path: PathBuf) -> PyResult<()> {
    if mpcfolio::plugins_loaded() {
        return Err(PluginError::new_err(format!(
            "{}: plugin libraries load once per process, and this one has loaded them; call \
             load_plugins before anything that uses a plugin (or set MPCFOLIO_PLUGIN_PATH)",
            path.display()
        )));
    }
    if !path.exists() {
        return Err(to_py(mpcfolio_core::Error::io(
            &path,
            std::io::Error::from(std::io::ErrorKind::NotFound),
        )));
    }
    mpcfolio::add_plugin_dirs(&[path]).map_err(to_py)
}

/// Every registered plugin, as `mpcfolio plugins list --json` lists them.
#[pyfunction]
fn plugins(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    let (table, _) = mpcfolio::plugin_table().map_err(to_py)?;
    to_python(py, &table)
}

// ---------------------------------------------------------------------------------------------
// Data.

/// A trajectory's states and controls.
type ArrayPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

#[pyclass(module = "mpcfolio._mpcfolio", name = "Dataset", frozen)]
#[derive(Clone)]
struct PyDataset {
    inner: Arc<Dataset>,
}

impl PyDataset {
    fn wrap(dataset: Dataset) -> Self {
        PyDataset {
            inner: Arc::new(dataset),
        }
    }

    /// Rows of every trajectory stacked, and where each begins (NumPy's `offsets`).
    fn stacked(&self, states: bool) -> (Vec<f64>, usize) {
        let system = self.inner.system();
        let width = if states { system.n() } else { system.m() };
        let mut out = Vec::with_capacity(self.inner.total_steps() * width);
        for t in self.inner.trajectories() {
            out.extend_from_slice(if states { &t.states } else { &t.controls });
        }
        (out, width)
    }
}

#[pymethods]
impl PyDataset {
    #[new]
    #[pyo3(signature = (states, controls, offsets, state_names, control_names, dt, provenance=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        states: PyReadonlyArray2<'_, f64>,
        controls: PyReadonlyArray2<'_, f64>,
        offsets: PyReadonlyArray1<'_, i64>,
        state_names: Vec<String>,
        control_names: Vec<String>,
        dt: f64,
        provenance: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        fn names(v: &[String]) -> Vec<&str> {
            v.iter().map(String::as_str).collect()
        }
        let system =
            System::new(&names(&state_names), &names(&control_names), dt).map_err(to_py)?;
        let (n, m) = (system.n(), system.m());
        let (sx, su) = (states.shape(), controls.shape());
        if sx[1] != n {
            return Err(invalid(
                "dataset",
                "states",
                format!("{} columns for {n} state names", sx[1]),
            ));
        }
        if su[1] != m || su[0] != sx[0] {
            return Err(invalid(
                "dataset",
                "controls",
                format!(
                    "shape ({}, {}); the states have {} rows and there are {m} control names",
                    su[0], su[1], sx[0]
                ),
            ));
        }
        let (xs, us) = (
            contiguous(&states, "states")?,
            contiguous(&controls, "controls")?,
        );
        let offsets: Vec<i64> = offsets.as_array().iter().copied().collect();
        let rows = sx[0] as i64;
        let valid = offsets.len() >= 2
            && offsets[0] == 0
            && offsets[offsets.len() - 1] == rows
            && offsets.windows(2).all(|w| w[0] < w[1]);
        if !valid {
            return Err(invalid(
                "dataset",
                "offsets",
                format!(
                    "{offsets:?}: must rise strictly from 0 to the row count {rows} (trajectory \
                     i is rows offsets[i]..offsets[i+1])"
                ),
            ));
        }
        let trajectories = offsets
            .windows(2)
            .map(|w| {
                let (a, b) = (w[0] as usize, w[1] as usize);
                Trajectory::new(
                    &system,
                    xs[a * n..b * n].to_vec(),
                    us[a * m..b * m].to_vec(),
                )
            })
            .collect::<mpcfolio_core::Result<Vec<_>>>()
            .map_err(to_py)?;
        let provenance = match provenance {
            Some(p) if !p.is_none() => serde_json::from_value(from_python(p)?)
                .map_err(|e| invalid("dataset", "provenance", e.to_string()))?,
            _ => Provenance::default(),
        };
        Ok(PyDataset::wrap(
            Dataset::new(system, trajectories, provenance).map_err(to_py)?,
        ))
    }

    /// Reads an mpcfolio .npz dataset.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let dataset = py.detach(|| data::read_npz(&path)).map_err(to_py)?;
        Ok(PyDataset::wrap(dataset))
    }

    /// Writes the dataset as an mpcfolio .npz (atomically).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let dataset = self.inner.clone();
        py.detach(|| data::write_npz(&dataset, &path))
            .map_err(to_py)
    }

    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (values, width) = self.stacked(true);
        matrix(py, values.len() / width.max(1), width, values)
    }

    #[getter]
    fn controls<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (values, width) = self.stacked(false);
        let rows = self.inner.total_steps();
        matrix(py, rows, width, values)
    }

    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let mut offsets = vec![0i64];
        for t in self.inner.trajectories() {
            offsets.push(offsets[offsets.len() - 1] + t.len() as i64);
        }
        offsets.into_pyarray(py)
    }

    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.inner.system().state_names.clone()
    }

    #[getter]
    fn control_names(&self) -> Vec<String> {
        self.inner.system().control_names.clone()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.inner.system().dt
    }

    #[getter]
    fn provenance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = serde_json::to_value(&self.inner.provenance)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        to_python(py, &json)
    }

    /// The SHA-256 of the data (names, dt and values; not the provenance).
    fn content_hash(&self) -> String {
        self.inner.content_hash()
    }

    fn total_steps(&self) -> usize {
        self.inner.total_steps()
    }

    fn __len__(&self) -> usize {
        self.inner.trajectories().len()
    }

    /// Each trajectory as (states T×n, controls T×m).
    fn trajectories<'py>(&self, py: Python<'py>) -> Vec<ArrayPair<'py>> {
        let system = self.inner.system();
        self.inner
            .trajectories()
            .iter()
            .map(|t| {
                (
                    matrix(py, t.len(), system.n(), t.states.clone()),
                    matrix(py, t.len(), system.m(), t.controls.clone()),
                )
            })
            .collect()
    }

    /// The trajectories at `indices` (repeats allowed), as a new dataset.
    fn subset(&self, indices: Vec<usize>) -> PyResult<Self> {
        let count = self.inner.trajectories().len();
        if let Some(bad) = indices.iter().find(|&&i| i >= count) {
            return Err(invalid(
                "dataset",
                "indices",
                format!("{bad}: the dataset has {count} trajectories"),
            ));
        }
        Ok(PyDataset::wrap(self.inner.subset(&indices)))
    }

    /// The paper's split by trajectory: (train, validation, test), seeded.
    #[pyo3(signature = (validation=0.15, test=0.15, seed=0))]
    fn split(&self, validation: f64, test: f64, seed: u64) -> PyResult<(Self, Self, Self)> {
        let count = self.inner.trajectories().len();
        let s = data::train_validation_test(count, validation, test, seed).map_err(to_py)?;
        let part = |i: &[usize]| PyDataset::wrap(self.inner.subset(i));
        Ok((part(&s.train), part(&s.validation), part(&s.test)))
    }

    fn __repr__(&self) -> String {
        let s = self.inner.system();
        format!(
            "Dataset({} trajectories, {} steps, states {:?}, controls {:?}, dt {})",
            self.inner.trajectories().len(),
            self.inner.total_steps(),
            s.state_names,
            s.control_names,
            s.dt
        )
    }
}

/// Generates a dataset as `mpcfolio data generate` does (the same seed gives the same data).
#[pyfunction]
#[pyo3(signature = (benchmark, trajs=100, steps=200, seed=100, input="uniform", on_unstable="fail"))]
fn generate(
    py: Python<'_>,
    benchmark: &str,
    trajs: usize,
    steps: usize,
    seed: u64,
    input: &str,
    on_unstable: &str,
) -> PyResult<PyDataset> {
    use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
    use mpcfolio_benchmarks::inputs::InputKind;
    use std::str::FromStr as _;
    let bench = registry()?.benchmark(benchmark).map_err(to_py)?;
    let input = InputKind::from_str(input).map_err(|_| {
        let names: Vec<&str> = InputKind::ALL.iter().map(|k| k.name()).collect();
        invalid(
            "data generate",
            "input",
            format!("{input}: one of {names:?}"),
        )
    })?;
    let on_unstable = OnUnstable::from_str(on_unstable).map_err(|_| {
        invalid(
            "data generate",
            "on_unstable",
            format!("{on_unstable}: one of fail, drop, truncate"),
        )
    })?;
    let spec = GenerateSpec {
        trajectories: trajs,
        steps,
        seed,
        input,
        on_unstable,
    };
    spec.validate().map_err(to_py)?;
    let generated = py
        .detach(|| generate(bench.as_ref(), &spec, &|| {}))
        .map_err(to_py)?;
    Ok(PyDataset::wrap(generated.dataset))
}

/// The dataset of an `mpcfolio.Dataset` (the Python wrapper keeps this class as `_inner`).
fn dataset_of(object: &Bound<'_, PyAny>) -> PyResult<Arc<Dataset>> {
    if let Ok(d) = object.cast::<PyDataset>() {
        return Ok(d.get().inner.clone());
    }
    let wrong = || {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "expected an mpcfolio.Dataset, got {}",
            object
                .get_type()
                .name()
                .map_or("?".into(), |n| n.to_string())
        ))
    };
    let inner = object.getattr("_inner").map_err(|_| wrong())?;
    let d = inner.cast::<PyDataset>().map_err(|_| wrong())?;
    Ok(d.get().inner.clone())
}

// ---------------------------------------------------------------------------------------------
// Models.

/// A fitted model: ``Model.load(run_dir_or_model_json)``.
///
/// ``predict(states, controls)`` steps a batch of model states; ``jacobians(state, control)``
/// gives ``(next, A, B)``; ``score(data, horizon=1)`` the h-step RMSE as ``mpcfolio model
/// eval``. A class with history (ARX, ARMLP, Koopman) has a model state longer than the
/// observation: ``model_states(states, controls)`` builds it along a trajectory.
#[pyclass(module = "mpcfolio", name = "Model", frozen)]
struct PyModel {
    model: Arc<dyn Model>,
    file: ModelFile,
}

#[pymethods]
impl PyModel {
    /// A fitted model: a tuning run's directory or a model.json.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let path = model_path(&path);
        let file = ModelFile::read(&path).map_err(to_py)?;
        let model = file.load(registry()?, &path, None).map_err(to_py)?;
        Ok(PyModel {
            model: Arc::from(model),
            file,
        })
    }

    #[getter]
    fn class_name(&self) -> String {
        self.file.class.clone()
    }

    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.file.config.to_json())
    }

    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.model.system().state_names.clone()
    }

    #[getter]
    fn control_names(&self) -> Vec<String> {
        self.model.system().control_names.clone()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.model.system().dt
    }

    /// Entries of the model state: the observation's n first, then any history the class
    /// keeps (ARX, ARMLP, Koopman lifting).
    #[getter]
    fn state_dim(&self) -> usize {
        self.model.state_dim()
    }

    /// The model state at each row of a trajectory (states T×n, controls T×m): T×state_dim.
    fn model_states<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        controls: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let system = self.model.system().clone();
        let (xs, rows) = matrix_arg(states, "states", None, system.n())?;
        let (us, _) = matrix_arg(controls, "controls", Some(rows), system.m())?;
        let traj = Trajectory::new(&system, xs, us).map_err(to_py)?;
        let d = self.model.state_dim();
        let mut out = vec![0.0; rows * d];
        for (t, z) in out.chunks_exact_mut(d).enumerate() {
            self.model.state_at(&traj, t, z);
        }
        Ok(matrix(py, rows, d, out))
    }

    /// One step from each row: model states (rows × state_dim, or rows × n for a model
    /// without history) and controls (rows × m) → next model states.
    /// `out`, a C-contiguous float64 array of rows × state_dim, receives the result instead of
    /// a new array (as NumPy's `out=`): no allocation per call. `check_finite=False` skips the
    /// check that C-contiguous float64 inputs hold no NaN or infinity (as SciPy's
    /// `check_finite`): one pass over the inputs, most of the call's overhead on a model as
    /// quick as ARX; a NaN then gives whatever the model makes of it.
    #[pyo3(signature = (states, controls, out=None, check_finite=true))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        controls: &Bound<'py, PyAny>,
        out: Option<Bound<'py, PyArray2<f64>>>,
        check_finite: bool,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (d, m) = (self.model.state_dim(), self.model.system().m());
        // C-contiguous float64 arrays of the right shapes pass without a copy: the model reads
        // NumPy's buffers and writes the result's. The GIL stays held, so that no Python thread
        // can write those buffers meanwhile (copies are what a released GIL would need).
        if let (Ok(x), Ok(u)) = (
            states.cast::<PyArray2<f64>>(),
            controls.cast::<PyArray2<f64>>(),
        ) {
            let (Ok(xr), Ok(ur)) = (x.try_readonly(), u.try_readonly()) else {
                return Err(DataError::new_err(
                    "states, controls: borrowed for writing elsewhere",
                ));
            };
            let rows = x.shape()[0];
            let shaped = x.shape()[1] == d && u.shape() == [rows, m];
            if let (true, Ok(xs), Ok(us)) = (shaped, xr.as_slice(), ur.as_slice()) {
                if !check_finite || (all_finite(xs) && all_finite(us)) {
                    let out = match out {
                        Some(out) if out.shape() == [rows, d] => out,
                        Some(out) => {
                            return Err(DataError::new_err(format!(
                                "out: shape {:?}; expected ({rows}, {d})",
                                out.shape()
                            )))
                        }
                        // Uninitialised (malloc, not calloc's fresh zero pages): every
                        // element is written below before the array is returned.
                        // SAFETY: `predict_batch` writes all rows × d values.
                        None => unsafe { PyArray2::<f64>::new(py, [rows, d], false) },
                    };
                    let mut written = out
                        .try_readwrite()
                        .map_err(|e| DataError::new_err(format!("out: not writable here ({e})")))?;
                    let slice = written.as_slice_mut()?;
                    self.model.predict_batch(xs, us, slice);
                    drop(written);
                    return Ok(out);
                }
            }
        }
        // A model with history takes its own state, not the observation: say so.
        let (xs, rows) = matrix_arg(states, "states", None, d).map_err(|e| {
            if d == self.model.system().n() {
                e
            } else {
                DataError::new_err(format!(
                    "{} (this {} model's state has {d} entries: see Model.model_states)",
                    e.value(py),
                    self.file.class
                ))
            }
        })?;
        let (us, _) = matrix_arg(controls, "controls", Some(rows), m)?;
        if out.is_some() {
            return Err(DataError::new_err(
                "out: needs states and controls as C-contiguous float64 arrays",
            ));
        }
        let model = self.model.clone();
        let out = py.detach(move || {
            let mut out = vec![0.0; xs.len()];
            model.predict_batch(&xs, &us, &mut out);
            out
        });
        Ok(matrix(py, rows, d, out))
    }

    /// Seconds per `predict` of these rows timed inside Rust (no Python in the loop): the
    /// benchmarks' baseline for the binding's overhead (bench/python_bench.py).
    fn _time_predict(
        &self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        controls: &Bound<'_, PyAny>,
        repeats: usize,
    ) -> PyResult<f64> {
        let (d, m) = (self.model.state_dim(), self.model.system().m());
        let (xs, rows) = matrix_arg(states, "states", None, d)?;
        let (us, _) = matrix_arg(controls, "controls", Some(rows), m)?;
        let model = self.model.clone();
        Ok(py.detach(move || {
            let mut out = vec![0.0; xs.len()];
            let started = std::time::Instant::now();
            for _ in 0..repeats.max(1) {
                model.predict_batch(&xs, &us, &mut out);
                std::hint::black_box(&mut out);
            }
            started.elapsed().as_secs_f64() / repeats.max(1) as f64
        }))
    }

    /// (next state, A = ∂s⁺/∂s, B = ∂s⁺/∂u) at one model state and control.
    #[allow(clippy::type_complexity)]
    fn jacobians<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        control: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
    )> {
        let (d, m) = (self.model.state_dim(), self.model.system().m());
        let (x, u) = (
            vector_arg(state, "state", d)?,
            vector_arg(control, "control", m)?,
        );
        let (mut next, mut a, mut b) = (vec![0.0; d], vec![0.0; d * d], vec![0.0; d * m]);
        self.model.jacobians(&x, &u, &mut next, &mut a, &mut b);
        Ok((
            next.into_pyarray(py),
            matrix(py, d, d, a),
            matrix(py, d, m, b),
        ))
    }

    /// The h-step RMSE on a dataset, as `mpcfolio model eval`: {rmse, per_dim, predictions}.
    #[pyo3(signature = (data, horizon=1))]
    fn score<'py>(
        &self,
        py: Python<'py>,
        data: &Bound<'py, PyAny>,
        horizon: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let dataset = dataset_of(data)?;
        if dataset.system() != self.model.system() {
            return Err(invalid(
                "model",
                "data",
                "the dataset's states, controls or dt are not the model's",
            ));
        }
        let model = self.model.clone();
        let r = py
            .detach(|| evaluate::rmse(model.as_ref(), &dataset, horizon))
            .map_err(to_py)?;
        let json = serde_json::json!({
            "horizon": horizon, "rmse": r.total, "per_dim": r.per_dim, "predictions": r.predictions,
        });
        to_python(py, &json)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({} {}, states {:?})",
            self.file.class,
            self.file.config.to_json(),
            self.model.system().state_names
        )
    }
}

/// Fits and scores one configuration as `mpcfolio model score` does, in this process:
/// {score, fold_scores, wall_s}.
#[pyfunction]
#[pyo3(signature = (data, config, folds=3, holdout=None, horizon=1, seed=0))]
fn model_score<'py>(
    py: Python<'py>,
    data: &Bound<'py, PyAny>,
    config: &Bound<'py, PyAny>,
    folds: usize,
    holdout: Option<f64>,
    horizon: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyAny>> {
    use mpcfolio_core::tune::autoselect::{autoselect_space, split};
    use mpcfolio_core::tune::model_tuner::select_classes;
    let registry = registry()?;
    let json = from_python(config)?;
    let classes = select_classes(registry, &["all".to_string()]).map_err(to_py)?;
    let space = autoselect_space(&classes).map_err(to_py)?;
    let config = space.complete_from_json(&json, true).map_err(to_py)?;
    let (class, own) = split(&config).map_err(to_py)?;
    let class = registry.model_class(class).map_err(to_py)?;
    let protocol = match holdout {
        Some(fraction) => Protocol::Holdout { fraction, seed },
        None => Protocol::KFold { folds, seed },
    };
    let dataset = dataset_of(data)?;
    let started = std::time::Instant::now();
    let evaluation = py
        .detach(|| evaluate::evaluate(class.as_ref(), &own, &dataset, &protocol, horizon, seed))
        .map_err(to_py)?;
    let json = serde_json::json!({
        "config": config.to_json(), "score": evaluation.score,
        "fold_scores": evaluation.fold_scores, "wall_s": started.elapsed().as_secs_f64(),
    });
    to_python(py, &json)
}

// ---------------------------------------------------------------------------------------------
// Ask/tell Bayesian optimisation.

#[pyclass(module = "mpcfolio._mpcfolio", name = "Optimizer")]
struct PyOptimizer {
    inner: BoOptimizer,
}

fn status_of(name: &str) -> PyResult<Status> {
    use std::str::FromStr as _;
    Status::from_str(name).map_err(|_| {
        invalid(
            "tell",
            "status",
            format!("{name}: one of success, crashed, timeout, invalid"),
        )
    })
}

fn trial_dict<'py>(
    py: Python<'py>,
    trial: &mpcfolio_core::bo::optimizer::Trial,
) -> PyResult<Bound<'py, PyAny>> {
    let json = serde_json::json!({
        "id": trial.id, "config": trial.config.to_json(), "origin": trial.origin,
        "status": trial.status, "cost": trial.cost,
    });
    to_python(py, &json)
}

#[pymethods]
impl PyOptimizer {
    /// `space`: our space JSON or ConfigSpace's (text). `init`: "sobol", "random",
    /// "default", a list of configurations (a portfolio, evaluated first, in order) or a
    /// portfolio file's path.
    #[new]
    #[pyo3(signature = (space, seed=0, init=None, n_init=None, budget=100))]
    fn new(
        space: &str,
        seed: u64,
        init: Option<&Bound<'_, PyAny>>,
        n_init: Option<usize>,
        budget: usize,
    ) -> PyResult<Self> {
        let json: serde_json::Value =
            serde_json::from_str(space).map_err(|e| invalid("space", "json", e.to_string()))?;
        let space = ConfigSpace::from_any_json(&json).map_err(to_py)?;
        let count = |default: usize| n_init.unwrap_or(default);
        let design = match init {
            None => match n_init {
                Some(n) => InitialDesign::Sobol { n },
                None => InitialDesign::smac_sobol(&space, budget),
            },
            Some(init) => {
                if let Ok(name) = init.extract::<String>() {
                    match name.as_str() {
                        "sobol" => match n_init {
                            Some(n) => InitialDesign::Sobol { n },
                            None => InitialDesign::smac_sobol(&space, budget),
                        },
                        "random" => InitialDesign::Random {
                            n: count((10 * space.len()).min(budget / 4).max(1)),
                        },
                        "default" => InitialDesign::Default,
                        path => {
                            let portfolio =
                                mpcfolio_core::portfolio::Portfolio::read(Path::new(path))
                                    .map_err(to_py)?;
                            let configurations = portfolio
                                .members
                                .iter()
                                .filter_map(|m| m.config.as_ref())
                                .map(|c| space.configuration_from_json(c))
                                .collect::<mpcfolio_core::Result<Vec<Configuration>>>()
                                .map_err(to_py)?;
                            InitialDesign::List { configurations }
                        }
                    }
                } else {
                    let list = init.cast::<PyList>().map_err(|_| {
                        SpaceError::new_err(
                            "init: \"sobol\", \"random\", \"default\", a portfolio file or a \
                             list of configuration dicts",
                        )
                    })?;
                    // Partial configurations are completed with the defaults, as portfolio
                    // members are.
                    let configurations = list
                        .iter()
                        .map(|c| {
                            space
                                .complete_from_json(&from_python(&c)?, true)
                                .map_err(to_py)
                        })
                        .collect::<PyResult<Vec<Configuration>>>()?;
                    InitialDesign::List { configurations }
                }
            }
        };
        let inner = BoOptimizer::new(space, Settings::new(seed, design)).map_err(to_py)?;
        Ok(PyOptimizer { inner })
    }

    /// The space as ConfigSpace 1.x JSON (`ConfigurationSpace.from_json` reads it).
    fn space_configspace_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner.space().to_configspace_json())
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Up to n new trials (fewer when the space is exhausted): dicts {id, config, origin}.
    #[pyo3(signature = (n=1))]
    fn ask<'py>(&mut self, py: Python<'py>, n: usize) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            match self.inner.try_ask().map_err(to_py)? {
                Some(trial) => out.push(trial_dict(py, &trial)?),
                None => break,
            }
        }
        Ok(out)
    }

    /// Reports a trial's cost (None for a failed one).
    #[pyo3(signature = (id, cost, status="success"))]
    fn tell(&mut self, id: u64, cost: Option<f64>, status: &str) -> PyResult<()> {
        self.inner.tell(id, status_of(status)?, cost).map_err(to_py)
    }

    /// Reports a configuration evaluated elsewhere (e.g. a portfolio's known cost); its id.
    #[pyo3(signature = (config, cost, status="success"))]
    fn tell_known(
        &mut self,
        config: &Bound<'_, PyAny>,
        cost: Option<f64>,
        status: &str,
    ) -> PyResult<u64> {
        let config = self
            .inner
            .space()
            .configuration_from_json(&from_python(config)?)
            .map_err(to_py)?;
        self.inner
            .tell_known(&config, status_of(status)?, cost)
            .map_err(to_py)
    }

    #[getter]
    fn trials<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        self.inner
            .trials()
            .iter()
            .map(|t| trial_dict(py, t))
            .collect()
    }

    #[getter]
    fn incumbent<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner
            .incumbent()
            .map(|t| trial_dict(py, t))
            .transpose()
    }
}

/// The configuration space of `tune model` over these model classes, as our JSON text.
#[pyfunction]
#[pyo3(signature = (models=vec!["auto".to_string()], configspace=false))]
fn model_space(models: Vec<String>, configspace: bool) -> PyResult<String> {
    use mpcfolio_core::tune::autoselect::autoselect_space;
    use mpcfolio_core::tune::model_tuner::select_classes;
    let classes = select_classes(registry()?, &models).map_err(to_py)?;
    let space = autoselect_space(&classes).map_err(to_py)?;
    let json = if configspace {
        space.to_configspace_json()
    } else {
        space.to_json()
    };
    serde_json::to_string(&json).map_err(|e| PyValueError::new_err(e.to_string()))
}

// ---------------------------------------------------------------------------------------------
// Controllers.

#[pyclass(module = "mpcfolio._mpcfolio", name = "Controller")]
struct PyController {
    built: Mutex<BuiltController>,
    file: ControllerFile,
    benchmark: Arc<dyn Benchmark>,
    /// The episode so far, for models whose state is a history: x_0..x_t and u_0..u_{t−1}.
    states: Vec<f64>,
    controls: Vec<f64>,
}

#[pymethods]
impl PyController {
    /// A controller file, or a `tune control` run directory (its controller.json); `model`
    /// replaces the file's model (a run directory or model.json).
    #[staticmethod]
    #[pyo3(signature = (path, model=None, benchmark=None))]
    fn from_file(
        path: PathBuf,
        model: Option<PathBuf>,
        benchmark: Option<String>,
    ) -> PyResult<Self> {
        let path = controller_path(&path);
        let mut file = ControllerFile::read(&path).map_err(to_py)?;
        if let Some(model) = model {
            let absolute = std::path::absolute(&model)
                .map_err(|e| to_py(mpcfolio_core::Error::io(&model, e)))?;
            file.model =
                mpcfolio_core::control::controller_file::ModelSource::File { path: absolute };
        }
        let registry = registry()?;
        let name = benchmark.unwrap_or_else(|| file.benchmark.clone());
        let bench = registry.benchmark(&name).map_err(to_py)?;
        let built = file.build(registry, bench.clone(), &path).map_err(to_py)?;
        Ok(PyController {
            built: Mutex::new(built),
            file,
            benchmark: bench,
            states: Vec::new(),
            controls: Vec::new(),
        })
    }

    #[getter]
    fn benchmark(&self) -> String {
        self.benchmark.name().to_string()
    }

    #[getter]
    fn optimizer(&self) -> String {
        self.file.optimizer.name.clone()
    }

    /// Starts a new episode: forgets the history and the optimizer's warm starts.
    fn reset(&mut self) {
        self.states.clear();
        self.controls.clear();
        self.built.lock().expect("controller").controller.reset();
    }

    /// The control for observation `obs` (the benchmark's state), given the episode so far.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mut built = self.built.lock().expect("controller");
        let (n, m) = (built.model.system().n(), built.model.system().m());
        let x = vector_arg(obs, "obs", n)?;
        self.states.extend_from_slice(&x);
        let mut z = vec![0.0; built.model.state_dim()];
        model_state_of_history(built.model.as_ref(), &self.states, &self.controls, &mut z)
            .map_err(to_py)?;
        let mut u = vec![0.0; m];
        let controller = &mut built.controller;
        py.detach(|| controller.control(&z, &mut u));
        self.controls.extend_from_slice(&u);
        Ok(u.into_pyarray(py))
    }

    /// Closed-loop episodes on the benchmark's true dynamics, as `mpcfolio control eval`:
    /// the first from the task's initial state, the others from seeded draws of the data's
    /// initial states. Returns [(score, trajectory dict)], the score with the infeasibility
    /// penalty.
    #[pyo3(signature = (episodes=1, seed=0))]
    fn evaluate<'py>(
        &mut self,
        py: Python<'py>,
        episodes: usize,
        seed: u64,
    ) -> PyResult<Vec<(f64, Bound<'py, PyAny>)>> {
        let bench = self.benchmark.clone();
        let built = &self.built;
        let rollouts = py
            .detach(|| {
                let mut built = built.lock().expect("controller");
                let mut rng = mpcfolio_core::rng::seeded(seed);
                (0..episodes.max(1))
                    .map(|e| {
                        let mut task: Task = bench.task();
                        if e > 0 {
                            bench.sample_data_initial_state(&mut rng, &mut task.initial_state);
                        }
                        built.run_on(bench.as_ref(), &task)
                    })
                    .collect::<mpcfolio_core::Result<Vec<_>>>()
            })
            .map_err(to_py)?;
        self.reset();
        rollouts
            .into_iter()
            .map(|r| {
                let (n, m) = (r.state_names.len(), r.control_names.len());
                let dict = PyDict::new(py);
                dict.set_item(
                    "states",
                    matrix(py, r.states.len() / n, n, r.states.clone()),
                )?;
                dict.set_item(
                    "controls",
                    matrix(py, r.controls.len() / m.max(1), m, r.controls.clone()),
                )?;
                dict.set_item("state_names", r.state_names.clone())?;
                dict.set_item("control_names", r.control_names.clone())?;
                dict.set_item("task_score", r.score)?;
                dict.set_item("termination", format!("{:?}", r.termination))?;
                dict.set_item("solve_seconds", r.solve_seconds.clone())?;
                Ok((r.penalised_score(), dict.into_any()))
            })
            .collect()
    }
}

// ---------------------------------------------------------------------------------------------
// Simulation, for the Gymnasium environments.

/// A float64 argument of `ndim` dimensions as a row-major vector and its shape: converted by
/// NumPy (another dtype or layout is copied once), then checked to be finite. Every failure is
/// a `DataError` naming the argument and the shape expected.
fn array_arg(
    object: &Bound<'_, PyAny>,
    name: &str,
    ndim: usize,
    expect: &str,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    // The common case without a call into NumPy: already C-contiguous float64.
    let fast = object
        .cast::<numpy::PyArrayDyn<f64>>()
        .ok()
        .filter(|a| a.ndim() == ndim)
        .and_then(|a| {
            Some((
                a.try_readonly().ok()?.as_slice().ok()?.to_vec(),
                a.shape().to_vec(),
            ))
        });
    if let Some((values, shape)) = fast {
        return finite(name, values, shape);
    }
    let numpy = object.py().import("numpy")?;
    let kwargs = PyDict::new(object.py());
    kwargs.set_item("dtype", "float64")?;
    let array = numpy
        .call_method("ascontiguousarray", (object,), Some(&kwargs))
        .map_err(|e| DataError::new_err(format!("{name}: {e}; expected {expect}")))?;
    let shape: Vec<usize> = array.getattr("shape")?.extract()?;
    if shape.len() != ndim {
        return Err(DataError::new_err(format!(
            "{name}: shape {shape:?}; expected {expect}"
        )));
    }
    let flat = array.call_method0("ravel")?;
    let flat = flat
        .cast::<PyArray1<f64>>()
        .map_err(|e| DataError::new_err(format!("{name}: {e}")))?;
    let values = flat
        .try_readonly()
        .map_err(|e| DataError::new_err(format!("{name}: {e}")))?
        .as_slice()?
        .to_vec();
    finite(name, values, shape)
}

/// Whether every value is finite. `v - v` is 0 for a finite value and NaN otherwise, summed in
/// independent lanes that the compiler vectorises (`all` would stop it); with AVX2 where the
/// CPU has it, since on a model as quick as ARX this check is most of a call's overhead.
fn all_finite(values: &[f64]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { all_finite_avx2(values) };
    }
    all_finite_lanes(values)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn all_finite_avx2(values: &[f64]) -> bool {
    all_finite_lanes(values)
}

#[inline(always)]
#[allow(clippy::eq_op)] // `v - v` on purpose: 0 when finite, NaN otherwise.
fn all_finite_lanes(values: &[f64]) -> bool {
    let mut lanes = [0.0f64; 16];
    let chunks = values.chunks_exact(16);
    let rest = chunks.remainder();
    for c in chunks {
        for (lane, v) in lanes.iter_mut().zip(c) {
            *lane += v - v;
        }
    }
    lanes.iter().all(|&l| l == 0.0) && rest.iter().all(|v| v.is_finite())
}

/// The values and shape of an array argument, or a `DataError` at its first non-finite value.
fn finite(name: &str, values: Vec<f64>, shape: Vec<usize>) -> PyResult<(Vec<f64>, Vec<usize>)> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let cols = if shape.len() == 2 {
            shape[1].max(1)
        } else {
            values.len()
        };
        let at = if shape.len() == 2 {
            format!("row {}, column {}", i / cols, i % cols)
        } else {
            format!("entry {i}")
        };
        return Err(DataError::new_err(format!(
            "{name}: {at} is {}; values must be finite",
            values[i]
        )));
    }
    Ok((values, shape))
}

/// A vector argument of exactly `len` entries.
fn vector_arg(object: &Bound<'_, PyAny>, name: &str, len: usize) -> PyResult<Vec<f64>> {
    let expect = format!("({len},)");
    let (values, shape) = array_arg(object, name, 1, &expect)?;
    if shape[0] != len {
        return Err(DataError::new_err(format!(
            "{name}: shape ({},); expected {expect}",
            shape[0]
        )));
    }
    Ok(values)
}

/// A matrix argument of `cols` columns (and `rows` rows when given); its row count.
fn matrix_arg(
    object: &Bound<'_, PyAny>,
    name: &str,
    rows: Option<usize>,
    cols: usize,
) -> PyResult<(Vec<f64>, usize)> {
    let expect = match rows {
        Some(r) => format!("({r}, {cols})"),
        None => format!("(rows, {cols})"),
    };
    let (values, shape) = array_arg(object, name, 2, &expect)?;
    if shape[1] != cols || rows.is_some_and(|r| r != shape[0]) {
        return Err(DataError::new_err(format!(
            "{name}: shape ({}, {}); expected {expect}",
            shape[0], shape[1]
        )));
    }
    Ok((values, shape[0]))
}

/// The stage's share of the task score, as a reward (higher is better): the benchmark's own
/// reward for reward-scored tasks; −dt (threshold tasks) or −1 (box tasks) while the state x
/// is outside the goal set.
fn stage_reward(
    score: &TaskScore,
    reward: Option<&mut (dyn StepReward + 'static)>,
    (x, u, x_next): (&[f64], &[f64], &[f64]),
    dt: f64,
) -> f64 {
    match (score, reward) {
        (TaskScore::RewardSum { .. }, Some(r)) => r.reward(x, u, x_next),
        (TaskScore::RewardSum { .. }, None) => 0.0,
        (s @ TaskScore::ThresholdSeconds { .. }, _) => {
            if s.outside(x).unwrap_or(false) {
                -dt
            } else {
                0.0
            }
        }
        (s @ TaskScore::StepsOutsideBox { .. }, _) => {
            if s.outside(x).unwrap_or(false) {
                -1.0
            } else {
                0.0
            }
        }
    }
}

/// A benchmark kept for the rest of the process: a simulator session borrows its simulator,
/// and sessions live in Python objects (a pointer per environment made; the registry holds
/// the benchmark anyway).
fn kept(bench: Arc<dyn Benchmark>) -> &'static Arc<dyn Benchmark> {
    Box::leak(Box::new(bench))
}

/// A user's URDF robot, as `data generate --urdf` builds it.
#[allow(clippy::too_many_arguments)]
fn urdf_benchmark(
    path: &Path,
    controls: &[String],
    dt: f64,
    substeps: usize,
    control_bounds: Option<(f64, f64)>,
    ground: Option<f64>,
    floating_base: Option<f64>,
) -> PyResult<Arc<dyn Benchmark>> {
    use mpcfolio_benchmarks::urdf_robots::{user_benchmark, UserUrdf};
    let bench = user_benchmark(&UserUrdf {
        path,
        controls,
        dt,
        substeps,
        control_bounds,
        ground,
        floating_base,
    })
    .map_err(to_py)?;
    Ok(Arc::new(bench))
}

/// One benchmark's simulator, task and reward, stepped from Python. Unsendable: a simulator
/// session belongs to the thread that made it.
#[pyclass(module = "mpcfolio._mpcfolio", name = "Simulation", unsendable)]
struct PySimulation {
    benchmark: &'static Arc<dyn Benchmark>,
    session: Box<dyn SimSession + 'static>,
    reward: Option<Box<dyn StepReward + 'static>>,
    task: Task,
    system: System,
    bounds: Vec<(f64, f64)>,
    rng: mpcfolio_core::rng::Rng,
}

impl PySimulation {
    fn of(bench: Arc<dyn Benchmark>, seed: u64) -> PyResult<Self> {
        let bench = kept(bench);
        let sim = bench.simulator().map_err(to_py)?;
        Ok(PySimulation {
            benchmark: bench,
            session: sim.session().map_err(to_py)?,
            reward: bench.step_reward().map_err(to_py)?,
            task: bench.task(),
            system: sim.system().clone(),
            bounds: sim.control_bounds().to_vec(),
            rng: mpcfolio_core::rng::seeded(seed),
        })
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (benchmark, seed=0))]
    fn new(benchmark: &str, seed: u64) -> PyResult<Self> {
        PySimulation::of(registry()?.benchmark(benchmark).map_err(to_py)?, seed)
    }

    /// A user's URDF robot: torques on the `controls` joints, as `data generate --urdf`.
    #[staticmethod]
    #[pyo3(signature = (path, controls, dt=0.05, substeps=10, control_bounds=None, ground=None, floating_base=None, seed=0))]
    #[allow(clippy::too_many_arguments)]
    fn from_urdf(
        path: PathBuf,
        controls: Vec<String>,
        dt: f64,
        substeps: usize,
        control_bounds: Option<(f64, f64)>,
        ground: Option<f64>,
        floating_base: Option<f64>,
        seed: u64,
    ) -> PyResult<Self> {
        let bench = urdf_benchmark(
            &path,
            &controls,
            dt,
            substeps,
            control_bounds,
            ground,
            floating_base,
        )?;
        PySimulation::of(bench, seed)
    }

    #[getter]
    fn name(&self) -> String {
        self.benchmark.name().to_string()
    }

    #[getter]
    fn description(&self) -> String {
        self.benchmark.description().to_string()
    }

    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.system.state_names.clone()
    }

    #[getter]
    fn control_names(&self) -> Vec<String> {
        self.system.control_names.clone()
    }

    #[getter]
    fn dt(&self) -> f64 {
        self.system.dt
    }

    /// (low, high) per control.
    #[getter]
    fn control_bounds(&self) -> Vec<(f64, f64)> {
        self.bounds.clone()
    }

    /// Control steps of the task's episode.
    #[getter]
    fn steps(&self) -> usize {
        self.task.steps
    }

    /// The task's score, as JSON (its kind and parameters).
    #[getter]
    fn task_score<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = serde_json::to_value(&self.task.score)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        to_python(py, &json)
    }

    /// Reseeds the draws of `sample_initial_state`.
    fn seed(&mut self, seed: u64) {
        self.rng = mpcfolio_core::rng::seeded(seed);
    }

    /// The task's fixed initial state.
    fn initial_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.task.initial_state.clone().into_pyarray(py)
    }

    /// A draw from the data's initial-state distribution (for MuJoCo robots, Gym's reset
    /// noise).
    fn sample_initial_state<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut x = self.task.initial_state.clone();
        self.benchmark
            .sample_data_initial_state(&mut self.rng, &mut x);
        x.into_pyarray(py)
    }

    /// One transition and its reward: (x_next, reward, None or the reason the step went
    /// unstable). The reward is the stage's share of the task score (higher is better): the
    /// benchmark's own reward for reward-scored tasks; −dt (threshold tasks) or −1 (box
    /// tasks) while the state x is outside the goal set. Over an episode the rewards sum to
    /// minus the score (plus the offset of a reward-scored task).
    fn transition<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, Option<String>)> {
        let x = vector_arg(x, "x", self.system.n())?;
        let u = vector_arg(u, "u", self.system.m())?;
        let mut next = vec![0.0; x.len()];
        let reason = match self.session.step(&x, &u, &mut next) {
            StepStatus::Ok => None,
            StepStatus::Unstable(reason) => Some(reason),
        };
        let reward = stage_reward(
            &self.task.score,
            self.reward.as_deref_mut(),
            (&x, &u, &next),
            self.system.dt,
        );
        Ok((next.into_pyarray(py), reward, reason))
    }

    /// The task score of an episode (states x_0..x_T, controls u_0..u_{T−1}), as tables
    /// report it; None when the task cannot score it.
    fn score(
        &mut self,
        states: &Bound<'_, PyAny>,
        controls: &Bound<'_, PyAny>,
    ) -> PyResult<Option<f64>> {
        let (n, m) = (self.system.n(), self.system.m());
        let (xs, rows) = matrix_arg(states, "states", None, n)?;
        let (us, _) = matrix_arg(controls, "controls", Some(rows.saturating_sub(1)), m)?;
        Ok(self
            .task
            .score_rollout(&xs, &us, (n, m), self.system.dt, self.reward.as_deref_mut()))
    }
}

/// What a stepping thread of a `VecSimulation` is asked to do.
enum Command {
    /// Step the thread's environments: their states and controls, row-major.
    Step { x: Vec<f64>, u: Vec<f64> },
}

/// A thread's answer: next states, rewards and instability reasons of its environments.
type Reply = Result<StepResult, String>;

struct Stepper {
    commands: std::sync::mpsc::Sender<Command>,
    replies: std::sync::mpsc::Receiver<Reply>,
    envs: std::ops::Range<usize>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// How long a thread waiting for its next command or reply spins before it sleeps. Waking a
/// sleeping thread costs tens of microseconds on a virtual machine (about 100 µs per
/// round trip measured here, more than two HalfCheetah steps), while back-to-back steps
/// arrive within a few; an idle environment costs this much spinning once, then sleeps.
const SPIN_BEFORE_SLEEP: std::time::Duration = std::time::Duration::from_micros(500);

/// The next message, spinning for `SPIN_BEFORE_SLEEP` before blocking.
fn recv_spinning<T>(rx: &std::sync::mpsc::Receiver<T>) -> Result<T, std::sync::mpsc::RecvError> {
    let started = std::time::Instant::now();
    loop {
        match rx.try_recv() {
            Ok(message) => return Ok(message),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                return Err(std::sync::mpsc::RecvError)
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                if started.elapsed() >= SPIN_BEFORE_SLEEP {
                    return rx.recv();
                }
                std::hint::spin_loop();
            }
        }
    }
}

/// Some environments' sessions and rewards, stepped by one thread.
struct Chunk {
    sessions: Vec<Box<dyn SimSession + 'static>>,
    rewards: Vec<Option<Box<dyn StepReward + 'static>>>,
}

impl Chunk {
    fn new(bench: &'static Arc<dyn Benchmark>, count: usize) -> mpcfolio_core::Result<Chunk> {
        let sim = bench.simulator()?;
        let mut chunk = Chunk {
            sessions: Vec::with_capacity(count),
            rewards: Vec::with_capacity(count),
        };
        for _ in 0..count {
            chunk.sessions.push(sim.session()?);
            chunk.rewards.push(bench.step_reward()?);
        }
        Ok(chunk)
    }

    /// Each environment's transition from its row of `x` under its row of `u`.
    fn step(&mut self, task: &Task, system: &System, x: &[f64], u: &[f64]) -> StepResult {
        let (n, m) = (system.n(), system.m());
        let count = self.sessions.len();
        let mut next = vec![0.0; count * n];
        let mut stage = Vec::with_capacity(count);
        let mut unstable = Vec::with_capacity(count);
        for (e, session) in self.sessions.iter_mut().enumerate() {
            let (xe, ue) = (&x[e * n..(e + 1) * n], &u[e * m..(e + 1) * m]);
            let out = &mut next[e * n..(e + 1) * n];
            unstable.push(match session.step(xe, ue, out) {
                StepStatus::Ok => None,
                StepStatus::Unstable(reason) => Some(reason),
            });
            stage.push(stage_reward(
                &task.score,
                self.rewards[e].as_deref_mut(),
                (xe, ue, out),
                system.dt,
            ));
        }
        (next, stage, unstable)
    }
}

/// Next states, rewards and instability reasons of a chunk's environments.
type StepResult = (Vec<f64>, Vec<f64>, Vec<Option<String>>);

/// n environments of one benchmark stepped together, their simulator sessions spread over
/// threads (one per core, at most one per environment): the calling thread steps the first
/// share itself while the stepping threads step the others. Each thread makes and keeps its
/// own sessions, since a session belongs to the thread that made it.
#[pyclass(module = "mpcfolio._mpcfolio", name = "VecSimulation", unsendable)]
struct PyVecSimulation {
    /// The calling thread's environments (the first `local_envs` of them).
    local: Chunk,
    local_envs: usize,
    steppers: Vec<Stepper>,
    n: usize,
    system: System,
    /// Episodes, kept here so that a step is one call: the benchmark, its task and control
    /// bounds, each environment's state, step count, initial-state draws and history.
    bench: &'static Arc<dyn Benchmark>,
    task: Task,
    bounds: Vec<(f64, f64)>,
    scorer: Option<Box<dyn StepReward + 'static>>,
    x: Vec<f64>,
    t: Vec<usize>,
    rngs: Vec<mpcfolio_core::rng::Rng>,
    task_start: bool,
    states: Vec<Vec<f64>>,
    controls: Vec<Vec<f64>>,
}

impl PyVecSimulation {
    /// Environment i's next episode: its first state, a fresh history.
    fn start(&mut self, i: usize) {
        let d = self.system.n();
        let mut x0 = self.task.initial_state.clone();
        if !self.task_start {
            self.bench
                .sample_data_initial_state(&mut self.rngs[i], &mut x0);
        }
        self.x[i * d..(i + 1) * d].copy_from_slice(&x0);
        self.t[i] = 0;
        self.states[i].clear();
        self.states[i].extend_from_slice(&x0);
        self.controls[i].clear();
    }

    /// Every environment's transition from `xs` under `us`: the stepping threads' shares
    /// sent off first, then the calling thread's own stepped while they work (with the GIL
    /// held: sessions stay on their thread, and one share's step is a fraction of a
    /// millisecond), then the threads' replies awaited without it.
    fn transitions(&mut self, py: Python<'_>, xs: &[f64], us: &[f64]) -> PyResult<Vec<Reply>> {
        let (n, m) = (self.system.n(), self.system.m());
        for s in &self.steppers {
            let command = Command::Step {
                x: xs[s.envs.start * n..s.envs.end * n].to_vec(),
                u: us[s.envs.start * m..s.envs.end * m].to_vec(),
            };
            if s.commands.send(command).is_err() {
                return Err(Error::new_err("make_vec: a stepping thread ended"));
            }
        }
        let local_envs = self.local_envs;
        let mut replies = Vec::with_capacity(self.steppers.len() + 1);
        replies.push(Ok(self.local.step(
            &self.task,
            &self.system,
            &xs[..local_envs * n],
            &us[..local_envs * m],
        )));
        // Unique: a channel's receiver is not shared between threads.
        let steppers = &mut self.steppers;
        replies.extend(py.detach(move || {
            steppers
                .iter()
                .map(|s| {
                    recv_spinning(&s.replies)
                        .unwrap_or_else(|_| Err("a stepping thread ended".to_string()))
                })
                .collect::<Vec<_>>()
        }));
        Ok(replies)
    }
}

/// What `VecSimulation.step_episodes` returns: observations, rewards, terminated, truncated,
/// the final observations of the episodes that ended, and their task scores.
type EpisodeStep<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// A stepping thread: `count` sessions and rewards of `bench`, stepping on each command.
fn stepper_loop(
    bench: &'static Arc<dyn Benchmark>,
    count: usize,
    commands: std::sync::mpsc::Receiver<Command>,
    replies: std::sync::mpsc::Sender<Reply>,
) {
    let made = Chunk::new(bench, count).and_then(|chunk| {
        let system = bench.simulator()?.system().clone();
        Ok((chunk, system))
    });
    let (mut chunk, system) = match made {
        Ok(parts) => parts,
        Err(e) => {
            let _ = replies.send(Err(e.to_string()));
            return;
        }
    };
    let _ = replies.send(Ok((Vec::new(), Vec::new(), Vec::new())));
    let task = bench.task();
    while let Ok(Command::Step { x, u }) = recv_spinning(&commands) {
        if replies
            .send(Ok(chunk.step(&task, &system, &x, &u)))
            .is_err()
        {
            return;
        }
    }
}

#[pymethods]
impl PyVecSimulation {
    /// `n` environments of `benchmark` over `threads` threads (default: one per core).
    #[new]
    #[pyo3(signature = (benchmark, n, threads=None))]
    fn new(benchmark: &str, n: usize, threads: Option<usize>) -> PyResult<Self> {
        if n == 0 {
            return Err(invalid("make_vec", "n", "0: at least one environment"));
        }
        let bench = kept(registry()?.benchmark(benchmark).map_err(to_py)?);
        let sim = bench.simulator().map_err(to_py)?;
        let system = sim.system().clone();
        let bounds = sim.control_bounds().to_vec();
        let scorer = bench.step_reward().map_err(to_py)?;
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let threads = threads.unwrap_or(cores).clamp(1, n);
        // Environments shared out as evenly as they go; thread 0 is the calling one.
        let share = |t: usize| n / threads + usize::from(t < n % threads);
        let local_envs = share(0);
        let local = Chunk::new(bench, local_envs).map_err(to_py)?;
        let mut steppers = Vec::with_capacity(threads - 1);
        let mut start = local_envs;
        for t in 1..threads {
            let count = share(t);
            let (commands, command_rx) = std::sync::mpsc::channel();
            let (reply_tx, replies) = std::sync::mpsc::channel();
            let thread = std::thread::Builder::new()
                .name(format!("mpcfolio-vec-{t}"))
                .spawn(move || stepper_loop(bench, count, command_rx, reply_tx))
                .map_err(|e| Error::new_err(format!("make_vec: a stepping thread: {e}")))?;
            match replies.recv() {
                Ok(Ok(_)) => {}
                Ok(Err(message)) => return Err(PluginError::new_err(message)),
                Err(_) => return Err(Error::new_err("make_vec: a stepping thread ended")),
            }
            steppers.push(Stepper {
                commands,
                replies,
                envs: start..start + count,
                thread: Some(thread),
            });
            start += count;
        }
        let task = bench.task();
        let mut vec = PyVecSimulation {
            local,
            local_envs,
            steppers,
            n,
            x: vec![0.0; n * system.n()],
            system,
            bench,
            task,
            bounds,
            scorer,
            t: vec![0; n],
            rngs: (0..n as u64).map(mpcfolio_core::rng::seeded).collect(),
            task_start: false,
            states: vec![Vec::new(); n],
            controls: vec![Vec::new(); n],
        };
        for i in 0..n {
            vec.start(i);
        }
        Ok(vec)
    }

    /// Starts every environment's episode: from the task's initial state, or from draws of
    /// the data's initial states (environment i's draws seeded by `seeds[i]`, when given).
    /// The observations (n × state).
    #[pyo3(signature = (seeds=None, task_start=false))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
        task_start: bool,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if let Some(seeds) = seeds {
            if seeds.len() != self.n {
                return Err(DataError::new_err(format!(
                    "seeds: {} seeds for {} environments",
                    seeds.len(),
                    self.n
                )));
            }
            self.rngs = seeds.into_iter().map(mpcfolio_core::rng::seeded).collect();
        }
        self.task_start = task_start;
        for i in 0..self.n {
            self.start(i);
        }
        Ok(matrix(py, self.n, self.system.n(), self.x.clone()))
    }

    /// One step of every environment under `actions` (n × control, clipped to the bounds),
    /// episodes kept here: an episode that ends (unstable, or after the task's steps) starts
    /// again in the same step, its last observation in `final_obs` and, when it ran its
    /// course, its task score in `scores` (NaN otherwise).
    fn step_episodes<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<EpisodeStep<'py>> {
        let (d, m) = (self.system.n(), self.system.m());
        let (mut us, _) = matrix_arg(actions, "actions", Some(self.n), m)?;
        for (j, u) in us.iter_mut().enumerate() {
            let (lo, hi) = self.bounds[j % m];
            *u = u.clamp(lo, hi);
        }
        let xs = std::mem::take(&mut self.x);
        let replies = self.transitions(py, &xs, &us);
        self.x = xs;
        let mut next = Vec::with_capacity(self.n * d);
        let mut rewards = Vec::with_capacity(self.n);
        let mut unstable = Vec::with_capacity(self.n);
        for reply in replies? {
            let (x, r, s) = reply.map_err(|e| Error::new_err(format!("make_vec: {e}")))?;
            next.extend(x);
            rewards.extend(r);
            unstable.extend(s);
        }
        let mut terminated = vec![false; self.n];
        let mut truncated = vec![false; self.n];
        let mut final_obs = vec![0.0; self.n * d];
        let mut scores = vec![f64::NAN; self.n];
        for i in 0..self.n {
            let row = &next[i * d..(i + 1) * d];
            self.controls[i].extend_from_slice(&us[i * m..(i + 1) * m]);
            self.states[i].extend_from_slice(row);
            self.t[i] += 1;
            terminated[i] = unstable[i].is_some() || row.iter().any(|v| !v.is_finite());
            truncated[i] = !terminated[i] && self.t[i] >= self.task.steps;
            if terminated[i] || truncated[i] {
                final_obs[i * d..(i + 1) * d].copy_from_slice(row);
                if truncated[i] {
                    let score = self.task.score_rollout(
                        &self.states[i],
                        &self.controls[i],
                        (d, m),
                        self.system.dt,
                        self.scorer.as_deref_mut(),
                    );
                    scores[i] = score.unwrap_or(f64::NAN);
                }
                self.start(i);
            } else {
                self.x[i * d..(i + 1) * d].copy_from_slice(row);
            }
        }
        Ok((
            matrix(py, self.n, d, self.x.clone()),
            rewards.into_pyarray(py),
            terminated.into_pyarray(py),
            truncated.into_pyarray(py),
            matrix(py, self.n, d, final_obs),
            scores.into_pyarray(py),
        ))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    #[getter]
    fn threads(&self) -> usize {
        self.steppers.len() + 1
    }
}

impl Drop for PyVecSimulation {
    fn drop(&mut self) {
        for s in &mut self.steppers {
            // Closing the channel ends the thread's loop.
            let (closed, _) = std::sync::mpsc::channel();
            drop(std::mem::replace(&mut s.commands, closed));
            if let Some(thread) = s.thread.take() {
                let _ = thread.join();
            }
        }
    }
}

/// A variant's base robot and variant name, as `HopperBigThigh` → (Hopper, BigThigh).
type RobotAndVariant = (String, String);

/// Every benchmark's name, with the base robot and variant of those that are variants; the
/// built-in ones alone with `builtin_only` (which reads no plugin library, so that
/// `load_plugins` can still follow).
#[pyfunction]
#[pyo3(signature = (builtin_only=false))]
fn benchmarks(builtin_only: bool) -> PyResult<Vec<(String, Option<RobotAndVariant>)>> {
    let builtin;
    let registry = if builtin_only && !mpcfolio::plugins_loaded() {
        builtin = mpcfolio::builtin_registry().map_err(to_py)?;
        &builtin
    } else {
        registry()?
    };
    Ok(registry
        .benchmarks()
        .map(|(b, _)| {
            (
                b.name().to_string(),
                b.variant_of().map(|(r, v)| (r.to_string(), v.to_string())),
            )
        })
        .collect())
}

#[pymodule]
fn _mpcfolio(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("DataError", py.get_type::<DataError>())?;
    m.add("SpaceError", py.get_type::<SpaceError>())?;
    m.add("PluginError", py.get_type::<PluginError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<PyDataset>()?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyOptimizer>()?;
    m.add_class::<PyController>()?;
    m.add_class::<PySimulation>()?;
    m.add_class::<PyVecSimulation>()?;
    m.add_function(wrap_pyfunction!(set_self_command, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(main, m)?)?;
    m.add_function(wrap_pyfunction!(load_plugins, m)?)?;
    m.add_function(wrap_pyfunction!(plugins, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(model_score, m)?)?;
    m.add_function(wrap_pyfunction!(model_space, m)?)?;
    m.add_function(wrap_pyfunction!(benchmarks, m)?)?;
    Ok(())
}

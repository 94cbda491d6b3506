//! Safe ownership of MuJoCo's model and data. A `MjModel` is immutable once shared and may be read
//! from many threads; each thread steps its own `Data`.

use crate::sys;
use mpcfolio_core::{Error, Result};
use std::ffi::{c_char, c_int, CStr, CString};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Once;

extern "C" {
    fn mpcf_install_handlers();
    fn mpcf_last_error() -> *const c_char;
    fn mpcf_last_warning() -> *const c_char;
    fn mpcf_load_xml_string(
        name: *const c_char,
        xml: *const c_char,
        len: c_int,
        err: *mut c_char,
        err_sz: c_int,
    ) -> *mut sys::mjModel;
    fn mpcf_load_xml_file(
        path: *const c_char,
        err: *mut c_char,
        err_sz: c_int,
    ) -> *mut sys::mjModel;
    fn mpcf_step(m: *const sys::mjModel, d: *mut sys::mjData, substeps: c_int) -> c_int;
    fn mpcf_kinematics(m: *const sys::mjModel, d: *mut sys::mjData) -> c_int;
    fn mpcf_forward(m: *const sys::mjModel, d: *mut sys::mjData) -> c_int;
}

/// The MuJoCo version the bindings were generated for (`mjVERSION_HEADER`).
pub const HEADER_VERSION: i32 = sys::mjVERSION_HEADER as i32;

static INIT: Once = Once::new();

/// Installs our error and warning handlers (once) and checks that the loaded library is the
/// version of the committed bindings: a different struct layout would corrupt memory silently.
pub fn init() -> Result<()> {
    // SAFETY: the shim's installer only stores function pointers in MuJoCo's globals; `Once`
    // runs it before any other MuJoCo call of this process.
    INIT.call_once(|| unsafe { mpcf_install_handlers() });
    let loaded = library_version();
    if loaded != HEADER_VERSION {
        return Err(Error::invalid(
            "libmujoco",
            "version",
            format!(
                "the loaded library is {loaded}, the bindings were built for {HEADER_VERSION} \
                 (install Debian's libmujoco-dev 2.2.2)"
            ),
        ));
    }
    Ok(())
}

/// mj_version() of the shared library actually loaded (e.g. 222 for 2.2.2).
pub fn library_version() -> i32 {
    // SAFETY: mj_version takes nothing and returns a constant.
    unsafe { sys::mj_version() }
}

/// `p` must be a NUL-terminated string that lives through the call (MuJoCo's and the shim's
/// messages are static buffers or names inside a model).
fn c_message(p: *const c_char) -> String {
    // SAFETY: every caller passes such a string (see above).
    unsafe { CStr::from_ptr(p) }
        .to_string_lossy()
        .trim()
        .to_string()
}

/// The last warning MuJoCo raised on this thread.
pub fn last_warning() -> String {
    // SAFETY: the shim returns its thread-local warning buffer, always NUL-terminated.
    c_message(unsafe { mpcf_last_warning() })
}

const ERR_LEN: usize = 1000;

pub struct MjModel {
    ptr: NonNull<sys::mjModel>,
    source: String,
}

// SAFETY: a compiled mjModel is plain memory that MuJoCo only reads during simulation; the only
// mutators (`set_gravity`, `set_timestep`) need `&mut self`.
unsafe impl Send for MjModel {}
// SAFETY: as for Send: shared references only read.
unsafe impl Sync for MjModel {}

impl std::fmt::Debug for MjModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MjModel")
            .field("source", &self.source)
            .field("nq", &self.nq())
            .field("nv", &self.nv())
            .field("nu", &self.nu())
            .finish()
    }
}

impl Drop for MjModel {
    fn drop(&mut self) {
        // SAFETY: the model was made by MuJoCo's loader, is owned here alone, and every Data
        // borrowing it is gone (their lifetime is tied to `&self`).
        unsafe { sys::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

fn loaded(ptr: *mut sys::mjModel, err: &[u8], source: &str) -> Result<MjModel> {
    match NonNull::new(ptr) {
        Some(ptr) => Ok(MjModel {
            ptr,
            source: source.to_string(),
        }),
        None => {
            let end = err.iter().position(|b| *b == 0).unwrap_or(err.len());
            let message = String::from_utf8_lossy(&err[..end]).trim().to_string();
            Err(Error::invalid(source, "MJCF", message))
        }
    }
}

impl MjModel {
    pub fn from_file(path: &Path) -> Result<MjModel> {
        init()?;
        let source = path.display().to_string();
        if !path.is_file() {
            return Err(Error::io(
                path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such MJCF file"),
            ));
        }
        let c_path = CString::new(source.as_bytes())
            .map_err(|_| Error::invalid(&source, "path", "contains a NUL byte"))?;
        let mut err = vec![0u8; ERR_LEN];
        // SAFETY: the path is NUL-terminated and `err` holds ERR_LEN bytes, as told.
        let ptr = unsafe {
            mpcf_load_xml_file(c_path.as_ptr(), err.as_mut_ptr().cast(), ERR_LEN as c_int)
        };
        loaded(ptr, &err, &source)
    }

    /// Compiles MJCF text; `name` is how errors refer to it. Files it includes are not found.
    pub fn from_xml(name: &str, xml: &str) -> Result<MjModel> {
        init()?;
        let file_name = Path::new(name)
            .file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_else(|| "model.xml".into());
        let c_name = CString::new(file_name)
            .map_err(|_| Error::invalid(name, "name", "contains a NUL byte"))?;
        let len = c_int::try_from(xml.len())
            .map_err(|_| Error::invalid(name, "MJCF", "larger than 2 GiB"))?;
        let mut err = vec![0u8; ERR_LEN];
        // SAFETY: the name is NUL-terminated, the XML is `len` bytes (the shim copies them) and
        // `err` holds ERR_LEN bytes, as told.
        let ptr = unsafe {
            mpcf_load_xml_string(
                c_name.as_ptr(),
                xml.as_ptr().cast(),
                len,
                err.as_mut_ptr().cast(),
                ERR_LEN as c_int,
            )
        };
        loaded(ptr, &err, name)
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    pub(crate) fn raw(&self) -> &sys::mjModel {
        // SAFETY: the pointer is MuJoCo's live model, owned by `self`.
        unsafe { self.ptr.as_ref() }
    }

    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    pub fn na(&self) -> usize {
        self.raw().na as usize
    }
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    pub fn nsite(&self) -> usize {
        self.raw().nsite as usize
    }
    pub fn njnt(&self) -> usize {
        self.raw().njnt as usize
    }

    /// How many objects of a kind the model has.
    pub fn count(&self, kind: ObjectKind) -> usize {
        let m = self.raw();
        (match kind {
            ObjectKind::Body => m.nbody,
            ObjectKind::Joint => m.njnt,
            ObjectKind::Geom => m.ngeom,
            ObjectKind::Site => m.nsite,
            ObjectKind::Actuator => m.nu,
        }) as usize
    }
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }
    pub fn gravity(&self) -> [f64; 3] {
        self.raw().opt.gravity
    }

    pub fn set_gravity(&mut self, g: [f64; 3]) -> Result<()> {
        if g.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                &self.source,
                "option gravity",
                format!("must be finite, got {g:?}"),
            ));
        }
        // SAFETY: `&mut self` is the only reference to the model.
        unsafe { self.ptr.as_mut() }.opt.gravity = g;
        Ok(())
    }

    /// MuJoCo's integration step in seconds (`<option timestep>`).
    pub fn set_timestep(&mut self, timestep: f64) -> Result<()> {
        if !(timestep.is_finite() && timestep > 0.0) {
            return Err(Error::invalid(
                &self.source,
                "option timestep",
                format!("must be a finite number > 0, got {timestep}"),
            ));
        }
        // SAFETY: `&mut self` is the only reference to the model.
        unsafe { self.ptr.as_mut() }.opt.timestep = timestep;
        Ok(())
    }

    /// One of the model's arrays; `len` must be its length as the model's counts give it.
    fn slice(&self, p: *const f64, len: usize) -> &[f64] {
        if len == 0 {
            return &[];
        }
        // SAFETY: MuJoCo allocates each model array with the length its counts give, which
        // is what every caller passes, and the model outlives the borrow of `self`.
        unsafe { std::slice::from_raw_parts(p, len) }
    }

    /// Masses MuJoCo compiled for each body (body 0 is the world).
    pub fn body_masses(&self) -> &[f64] {
        self.slice(self.raw().body_mass, self.nbody())
    }

    /// Per actuator: Some((lo, hi)) when its control is limited.
    pub fn control_ranges(&self) -> Vec<Option<(f64, f64)>> {
        let m = self.raw();
        let ranges = self.slice(m.actuator_ctrlrange, 2 * self.nu());
        (0..self.nu())
            .map(|i| {
                // SAFETY: actuator_ctrllimited has nu entries and i < nu.
                let limited = unsafe { *m.actuator_ctrllimited.add(i) } != 0;
                limited.then(|| (ranges[2 * i], ranges[2 * i + 1]))
            })
            .collect()
    }

    pub fn id(&self, kind: ObjectKind, name: &str) -> Option<usize> {
        let c = CString::new(name).ok()?;
        // SAFETY: the model is live and the name NUL-terminated; MuJoCo returns -1 for none.
        let id = unsafe { sys::mj_name2id(self.ptr.as_ptr(), kind as c_int, c.as_ptr()) };
        (id >= 0).then_some(id as usize)
    }

    /// The id of a named object, or an error naming it and the model.
    pub fn require(&self, kind: ObjectKind, name: &str) -> Result<usize> {
        self.id(kind, name).ok_or_else(|| {
            Error::invalid(
                &self.source,
                format!("{} `{name}`", kind.label()),
                "no such object in the model",
            )
        })
    }

    pub fn name(&self, kind: ObjectKind, id: usize) -> Option<String> {
        let count = self.count(kind);
        if id >= count {
            return None;
        }
        // SAFETY: the model is live and id < the count of its kind, so MuJoCo returns a name
        // stored in the model (or NULL).
        let p = unsafe { sys::mj_id2name(self.ptr.as_ptr(), kind as c_int, id as c_int) };
        (!p.is_null()).then(|| c_message(p))
    }

    /// Names of the state x = [qpos; qvel; act]: one per coordinate, after its joint.
    pub fn state_names(&self) -> Vec<String> {
        let m = self.raw();
        let njnt = m.njnt as usize;
        let mut qpos = vec![String::new(); self.nq()];
        let mut qvel = vec![String::new(); self.nv()];
        for j in 0..njnt {
            let name = self
                .name(ObjectKind::Joint, j)
                .unwrap_or_else(|| format!("joint{j}"));
            // SAFETY: the jnt_* arrays have njnt entries and j < njnt.
            let (qadr, vadr, ty) = unsafe {
                (
                    *m.jnt_qposadr.add(j) as usize,
                    *m.jnt_dofadr.add(j) as usize,
                    *m.jnt_type.add(j),
                )
            };
            let (nq, nv) = match ty as u32 {
                sys::mjtJoint__mjJNT_FREE => (7, 6),
                sys::mjtJoint__mjJNT_BALL => (4, 3),
                _ => (1, 1),
            };
            for k in 0..nq {
                qpos[qadr + k] = if nq == 1 {
                    format!("qpos.{name}")
                } else {
                    format!("qpos.{name}.{k}")
                };
            }
            for k in 0..nv {
                qvel[vadr + k] = if nv == 1 {
                    format!("qvel.{name}")
                } else {
                    format!("qvel.{name}.{k}")
                };
            }
        }
        let act = (0..self.na()).map(|i| format!("act{i}"));
        qpos.into_iter().chain(qvel).chain(act).collect()
    }

    pub fn control_names(&self) -> Vec<String> {
        (0..self.nu())
            .map(|i| {
                self.name(ObjectKind::Actuator, i)
                    .filter(|n| !n.is_empty())
                    .unwrap_or_else(|| format!("u{i}"))
            })
            .collect()
    }

    /// Length of the state [qpos; qvel; act].
    pub fn state_len(&self) -> usize {
        self.nq() + self.nv() + self.na()
    }
}

#[derive(Clone, Copy, Debug)]
#[repr(u32)]
pub enum ObjectKind {
    Body = sys::mjtObj__mjOBJ_BODY,
    Joint = sys::mjtObj__mjOBJ_JOINT,
    Geom = sys::mjtObj__mjOBJ_GEOM,
    Site = sys::mjtObj__mjOBJ_SITE,
    Actuator = sys::mjtObj__mjOBJ_ACTUATOR,
}

impl ObjectKind {
    fn label(self) -> &'static str {
        match self {
            ObjectKind::Body => "body",
            ObjectKind::Joint => "joint",
            ObjectKind::Geom => "geom",
            ObjectKind::Site => "site",
            ObjectKind::Actuator => "actuator",
        }
    }
}

/// Why a step could not be trusted.
#[derive(Clone, Debug, PartialEq)]
pub enum Instability {
    /// MuJoCo found a bad qpos/qvel/qacc and reset the data (its warning text).
    Warning(String),
    /// The state after the step holds NaN or infinity.
    NonFinite,
    /// MuJoCo raised an error (its message); the data was reset.
    Error(String),
}

impl std::fmt::Display for Instability {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Instability::Warning(w) => write!(f, "MuJoCo warning: {w}"),
            Instability::NonFinite => write!(f, "non-finite state"),
            Instability::Error(e) => write!(f, "MuJoCo error: {e}"),
        }
    }
}

const UNSTABLE_WARNINGS: [u32; 3] = [
    sys::mjtWarning__mjWARN_BADQPOS,
    sys::mjtWarning__mjWARN_BADQVEL,
    sys::mjtWarning__mjWARN_BADQACC,
];

/// One thread's simulation state of a model.
pub struct Data<'m> {
    model: &'m MjModel,
    ptr: NonNull<sys::mjData>,
}

// SAFETY: mjData is owned memory touched only through `&mut self`.
unsafe impl Send for Data<'_> {}

impl Drop for Data<'_> {
    fn drop(&mut self) {
        // SAFETY: the data was made by mj_makeData and is owned here alone.
        unsafe { sys::mj_deleteData(self.ptr.as_ptr()) }
    }
}

impl<'m> Data<'m> {
    pub fn new(model: &'m MjModel) -> Result<Data<'m>> {
        // SAFETY: the model is live for 'm, which the data's lifetime is bound to.
        let ptr = unsafe { sys::mj_makeData(model.ptr.as_ptr()) };
        let ptr = NonNull::new(ptr).ok_or_else(|| {
            Error::invalid(
                model.source(),
                "mjData",
                "MuJoCo could not allocate the data",
            )
        })?;
        Ok(Data { model, ptr })
    }

    pub fn model(&self) -> &'m MjModel {
        self.model
    }

    fn raw(&self) -> &sys::mjData {
        // SAFETY: the pointer is MuJoCo's live data, owned by `self`.
        unsafe { self.ptr.as_ref() }
    }

    /// One of the data's arrays, mutably for the borrow of `self`; `len` must be its length as
    /// the model's counts give it.
    fn slice_mut(&mut self, p: *mut f64, len: usize) -> &mut [f64] {
        if len == 0 {
            return &mut [];
        }
        // SAFETY: mj_makeData allocates each array with the length its counts give, which is
        // what every caller passes; `&mut self` makes this the only reference into the data.
        unsafe { std::slice::from_raw_parts_mut(p, len) }
    }

    /// One of the data's arrays, read-only; `len` as for `slice_mut`.
    fn slice(&self, p: *const f64, len: usize) -> &[f64] {
        if len == 0 {
            return &[];
        }
        // SAFETY: as for `slice_mut`, and `&self` allows no writer meanwhile.
        unsafe { std::slice::from_raw_parts(p, len) }
    }

    pub fn qpos(&mut self) -> &mut [f64] {
        let (p, n) = (self.raw().qpos, self.model.nq());
        self.slice_mut(p, n)
    }
    pub fn qvel(&mut self) -> &mut [f64] {
        let (p, n) = (self.raw().qvel, self.model.nv());
        self.slice_mut(p, n)
    }
    pub fn act(&mut self) -> &mut [f64] {
        let (p, n) = (self.raw().act, self.model.na());
        self.slice_mut(p, n)
    }
    pub fn ctrl(&mut self) -> &mut [f64] {
        let (p, n) = (self.raw().ctrl, self.model.nu());
        self.slice_mut(p, n)
    }
    pub fn time(&self) -> f64 {
        self.raw().time
    }

    /// Back to the model's reference configuration (mj_resetData): zero velocity, time and
    /// solver warm start.
    pub fn reset(&mut self) {
        // SAFETY: the model and data are live and belong together.
        unsafe { sys::mj_resetData(self.model.ptr.as_ptr(), self.ptr.as_ptr()) }
    }

    /// Forgets the solver warm start, so a step depends on the state alone.
    pub fn clear_warmstart(&mut self) {
        let (p, n) = (self.raw().qacc_warmstart, self.model.nv());
        self.slice_mut(p, n).fill(0.0);
    }

    /// Writes x = [qpos; qvel; act].
    pub fn set_state(&mut self, x: &[f64]) {
        let (nq, nv) = (self.model.nq(), self.model.nv());
        self.qpos().copy_from_slice(&x[..nq]);
        self.qvel().copy_from_slice(&x[nq..nq + nv]);
        self.act().copy_from_slice(&x[nq + nv..]);
    }

    pub fn state(&mut self, x: &mut [f64]) {
        let (nq, nv) = (self.model.nq(), self.model.nv());
        x[..nq].copy_from_slice(self.qpos());
        x[nq..nq + nv].copy_from_slice(self.qvel());
        x[nq + nv..].copy_from_slice(self.act());
    }

    fn unstable_count(&self) -> i32 {
        let w = &self.raw().warning;
        UNSTABLE_WARNINGS
            .iter()
            .map(|&k| w[k as usize].number)
            .sum()
    }

    /// `substeps` calls of mj_step. MuJoCo resets the data silently when the simulation
    /// diverges; that (and a non-finite state) is reported here.
    pub fn step(&mut self, substeps: usize) -> Result<(), Instability> {
        let before = self.unstable_count();
        // SAFETY: the model and data are live and belong together; the shim catches MuJoCo's
        // errors instead of letting them exit.
        let failed = unsafe {
            mpcf_step(
                self.model.ptr.as_ptr(),
                self.ptr.as_ptr(),
                substeps as c_int,
            )
        };
        if failed != 0 {
            // SAFETY: the shim's thread-local error buffer, always NUL-terminated.
            let message = c_message(unsafe { mpcf_last_error() });
            self.reset();
            return Err(Instability::Error(message));
        }
        if self.unstable_count() != before {
            return Err(Instability::Warning(last_warning()));
        }
        let finite = {
            let (nq, nv) = (self.model.nq(), self.model.nv());
            let r = self.raw();
            let all = |p: *mut f64, n: usize| self.slice(p, n).iter().all(|v| v.is_finite());
            all(r.qpos, nq) && all(r.qvel, nv)
        };
        if finite {
            Ok(())
        } else {
            Err(Instability::NonFinite)
        }
    }

    /// Poses of bodies and sites of the current qpos (mj_kinematics + mj_comPos).
    pub fn kinematics(&mut self) -> Result<()> {
        // SAFETY: the model and data are live and belong together; errors are caught.
        let failed = unsafe { mpcf_kinematics(self.model.ptr.as_ptr(), self.ptr.as_ptr()) };
        self.check_guarded(failed)
    }

    pub fn forward(&mut self) -> Result<()> {
        // SAFETY: the model and data are live and belong together; errors are caught.
        let failed = unsafe { mpcf_forward(self.model.ptr.as_ptr(), self.ptr.as_ptr()) };
        self.check_guarded(failed)
    }

    fn check_guarded(&mut self, failed: c_int) -> Result<()> {
        if failed == 0 {
            return Ok(());
        }
        // SAFETY: the shim's thread-local error buffer, always NUL-terminated.
        let message = c_message(unsafe { mpcf_last_error() });
        self.reset();
        Err(Error::invalid(self.model.source(), "MuJoCo", message))
    }

    /// Entry `id` of an array of `count` 3-vectors; an id out of range panics with the id and
    /// the count (it is a bug of the caller, who got the id from this model).
    fn vec3(&self, p: *const f64, id: usize, count: usize, what: &str) -> [f64; 3] {
        assert!(
            id < count,
            "{what} id {id} is out of range: {} has {count}",
            self.model.source()
        );
        let s = &self.slice(p, 3 * count)[3 * id..3 * id + 3];
        [s[0], s[1], s[2]]
    }

    /// World position of a body's frame (after `kinematics`).
    pub fn body_position(&self, body: usize) -> [f64; 3] {
        self.vec3(self.raw().xpos, body, self.model.nbody(), "body")
    }

    /// World position of a body's centre of mass (after `kinematics`).
    pub fn body_com(&self, body: usize) -> [f64; 3] {
        self.vec3(self.raw().xipos, body, self.model.nbody(), "body")
    }

    pub fn site_position(&self, site: usize) -> [f64; 3] {
        self.vec3(self.raw().site_xpos, site, self.model.nsite(), "site")
    }

    /// Mass-weighted centre of mass of bodies 1.. (the whole robot), after `kinematics`.
    pub fn robot_com(&self) -> [f64; 3] {
        let masses = self.model.body_masses();
        let mut c = [0.0; 3];
        let mut total = 0.0;
        for (b, &mass) in masses.iter().enumerate().skip(1) {
            let p = self.body_com(b);
            for k in 0..3 {
                c[k] += mass * p[k];
            }
            total += mass;
        }
        c.map(|v| v / total)
    }

    /// Raw pointers for code that must call MuJoCo directly (benchmarks against C).
    pub fn as_raw(&mut self) -> *mut sys::mjData {
        self.ptr.as_ptr()
    }
}

impl MjModel {
    pub fn as_raw(&self) -> *const sys::mjModel {
        self.ptr.as_ptr()
    }
}

//! The interface a plugin library exports, in `abi_stable` types only: numbers cross as
//! slices of f64 with their dimensions, metadata and configurations as JSON text, errors as
//! strings. Fitted models, controllers, costs, simulators and their sessions are opaque
//! `sabi_trait` objects, so either side can implement them (the host passes its models and
//! costs into an optimizer plugin through the same objects).
//!
//! Methods are only ever added at the end of a trait (after its `last_prefix_field`), so a
//! host of interface 1.x loads plugins of any 1.y.

// abi_stable's `sabi_trait` expansion defines impls inside a const block, and its vtable
// entries for `FfiCost::stage_derivatives` (five output slices) are long.
#![allow(
    non_local_definitions,
    clippy::too_many_arguments,
    clippy::type_complexity
)]

use abi_stable::library::RootModule;
use abi_stable::sabi_types::VersionStrings;
use abi_stable::std_types::{
    RArc, RBox, ROption, RResult, RSlice, RSliceMut, RStr, RString, RVec, Tuple2,
};
use abi_stable::{declare_root_module_statics, sabi_trait, StableAbi};

/// The interface version, checked by `abi_stable` at load time: another major version is
/// refused, a newer minor version is accepted.
pub const INTERFACE_VERSION: &str = "2.0.0";

/// The name of the symbol holding a plugin's `LibHeader` (`abi_stable`'s mangling of
/// "root module loader"); `export_plugins!` defines it without needing `abi_stable` in the
/// plugin's own dependencies. A test checks it against `abi_stable`.
pub const ROOT_SYMBOL: &str = "_1as_0lib_1header_0root_bmodule_bloader";

pub type FfiResult<T> = RResult<T, RString>;

/// A dataset: `lengths[i]` rows of trajectory i, its states (n per row) and controls (m per
/// row) concatenated in order.
#[repr(C)]
#[derive(StableAbi, Clone, Debug)]
pub struct FfiDataset {
    /// `System` as JSON.
    pub system: RString,
    /// `Provenance` as JSON.
    pub provenance: RString,
    pub states: RVec<f64>,
    pub controls: RVec<f64>,
    pub lengths: RVec<u64>,
}

/// x⁺ = A·s + B·u + c, row-major (A: d×d, B: d×m).
#[repr(C)]
#[derive(StableAbi, Clone, Debug)]
pub struct FfiLinearForm {
    pub a: RVec<f64>,
    pub b: RVec<f64>,
    pub c: RVec<f64>,
}

/// (x−g)ᵀQ(x−g) + uᵀRu, terminal (x−g)ᵀF(x−g), row-major.
#[repr(C)]
#[derive(StableAbi, Clone, Debug)]
pub struct FfiQuadratic {
    pub q: RVec<f64>,
    pub r: RVec<f64>,
    pub f: RVec<f64>,
    pub goal: RVec<f64>,
}

/// A ChaCha8 stream position, so a plugin draws exactly what the host's generator would and
/// the host continues after it.
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug)]
pub struct FfiRng {
    pub seed: [u8; 32],
    pub stream: u64,
    pub word_pos_lo: u64,
    pub word_pos_hi: u64,
}

/// A controller's answer: status 0 solved, 1 fallback, 2 failed (with `message`).
#[repr(C)]
#[derive(StableAbi, Clone, Debug)]
pub struct FfiControlStep {
    pub status: u8,
    pub message: RString,
    pub iterations: u64,
}

/// An optimal control problem: the cost is an object (the host's), bounds are flat
/// (lower, upper) pairs.
#[repr(C)]
#[derive(StableAbi)]
pub struct FfiOcp {
    pub cost: FfiCostBox,
    pub control_bounds: RVec<f64>,
    pub state_bounds: ROption<RVec<f64>>,
    pub dt: f64,
}

pub type FfiModelBox = FfiModel_TO<'static, RBox<()>>;
pub type FfiModelClassBox = FfiModelClass_TO<'static, RArc<()>>;
pub type FfiOptimizerBox = FfiOptimizerClass_TO<'static, RArc<()>>;
pub type FfiControllerBox = FfiController_TO<'static, RBox<()>>;
pub type FfiCostBox = FfiCost_TO<'static, RArc<()>>;
pub type FfiSimulatorClassBox = FfiSimulatorClass_TO<'static, RArc<()>>;
pub type FfiSimulatorBox = FfiSimulator_TO<'static, RArc<()>>;
pub type FfiSessionBox = FfiSimSession_TO<'static, RBox<()>>;
pub type FfiBenchmarkBox = FfiBenchmark_TO<'static, RArc<()>>;
pub type FfiRewardBox = FfiStepReward_TO<'static, RBox<()>>;

#[sabi_trait]
pub trait FfiModelClass: Send + Sync {
    /// {"name", "version", "description", "space" (ConfigSpace JSON), "capabilities"}.
    fn info(&self) -> FfiResult<RString>;
    fn fit(&self, data: &FfiDataset, config: RStr<'_>, seed: u64) -> FfiResult<FfiModelBox>;
    #[sabi(last_prefix_field)]
    fn load(
        &self,
        system: RStr<'_>,
        config: RStr<'_>,
        parameters: RStr<'_>,
    ) -> FfiResult<FfiModelBox>;
}

#[sabi_trait]
pub trait FfiModel: Send + Sync {
    /// {"system", "state_dim", "history"}.
    fn info(&self) -> FfiResult<RString>;
    /// The model state at the last of `rows` rows (the trajectory's rows up to t, at most
    /// `history` of them, so padding before the first row applies as in the native trait).
    fn state_at(
        &self,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        t: u64,
        out: RSliceMut<'_, f64>,
    ) -> FfiResult<()>;
    /// `Model::workspace_len` and `Model::jacobians_workspace_len`: [batch of `rows`, Jacobians].
    fn workspace_lens(&self, rows: u64) -> FfiResult<Tuple2<u64, u64>>;
    /// `Model::predict_with`, in the host's workspace.
    fn predict_with(
        &self,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        out: RSliceMut<'_, f64>,
        work: RSliceMut<'_, f64>,
    ) -> FfiResult<()>;
    /// `Model::predict_with_f32` (single-precision products where the model has them).
    fn predict_with_f32(
        &self,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        out: RSliceMut<'_, f64>,
        work: RSliceMut<'_, f64>,
    ) -> FfiResult<()>;
    /// The fitted parameters as JSON text.
    fn parameters(&self) -> FfiResult<RString>;
    fn linear_form(&self) -> FfiResult<ROption<FfiLinearForm>>;
    /// `Model::jacobians_with`, in the host's workspace.
    #[sabi(last_prefix_field)]
    fn jacobians_with(
        &self,
        state: RSlice<'_, f64>,
        control: RSlice<'_, f64>,
        next: RSliceMut<'_, f64>,
        a: RSliceMut<'_, f64>,
        b: RSliceMut<'_, f64>,
        work: RSliceMut<'_, f64>,
    ) -> FfiResult<()>;
}

#[sabi_trait]
pub trait FfiCost: Send + Sync {
    /// [n, m].
    fn dims(&self) -> FfiResult<RVec<u64>>;
    fn stage(&self, x: RSlice<'_, f64>, u: RSlice<'_, f64>) -> FfiResult<f64>;
    fn terminal(&self, x: RSlice<'_, f64>) -> FfiResult<f64>;
    /// Writes lx, lu, lxx, luu, lux; Ok(false) when not differentiable.
    fn stage_derivatives(
        &self,
        x: RSlice<'_, f64>,
        u: RSlice<'_, f64>,
        lx: RSliceMut<'_, f64>,
        lu: RSliceMut<'_, f64>,
        lxx: RSliceMut<'_, f64>,
        luu: RSliceMut<'_, f64>,
        lux: RSliceMut<'_, f64>,
    ) -> FfiResult<bool>;
    fn terminal_derivatives(
        &self,
        x: RSlice<'_, f64>,
        lx: RSliceMut<'_, f64>,
        lxx: RSliceMut<'_, f64>,
    ) -> FfiResult<bool>;
    #[sabi(last_prefix_field)]
    fn quadratic(&self) -> FfiResult<ROption<FfiQuadratic>>;
}

#[sabi_trait]
pub trait FfiOptimizerClass: Send + Sync {
    /// {"name", "version", "description", "space", "needs"}.
    fn info(&self) -> FfiResult<RString>;
    #[sabi(last_prefix_field)]
    fn build(
        &self,
        config: RStr<'_>,
        model: FfiModelBox,
        ocp: FfiOcp,
        seed: u64,
    ) -> FfiResult<FfiControllerBox>;
}

#[sabi_trait]
pub trait FfiController: Send {
    fn reset(&mut self) -> FfiResult<()>;
    #[sabi(last_prefix_field)]
    fn control(&mut self, z: RSlice<'_, f64>, u: RSliceMut<'_, f64>) -> FfiResult<FfiControlStep>;
}

#[sabi_trait]
pub trait FfiSimulatorClass: Send + Sync {
    /// {"name", "version", "description", "space"}.
    fn info(&self) -> FfiResult<RString>;
    /// A simulator of the model file at `path` under a configuration of the class's space.
    #[sabi(last_prefix_field)]
    fn open(&self, path: RStr<'_>, config: RStr<'_>) -> FfiResult<FfiSimulatorBox>;
}

#[sabi_trait]
pub trait FfiSimulator: Send + Sync {
    /// {"name", "system", "control_bounds": [[lo, hi], …]}.
    fn info(&self) -> FfiResult<RString>;
    #[sabi(last_prefix_field)]
    fn session(&self) -> FfiResult<FfiSessionBox>;
}

#[sabi_trait]
pub trait FfiSimSession {
    /// RNone for a stable step, RSome(reason) for an unstable one.
    #[sabi(last_prefix_field)]
    fn step(
        &mut self,
        x: RSlice<'_, f64>,
        u: RSlice<'_, f64>,
        x_next: RSliceMut<'_, f64>,
    ) -> FfiResult<ROption<RString>>;
}

#[sabi_trait]
pub trait FfiStepReward {
    #[sabi(last_prefix_field)]
    fn reward(
        &mut self,
        x: RSlice<'_, f64>,
        u: RSlice<'_, f64>,
        x_next: RSlice<'_, f64>,
    ) -> FfiResult<f64>;
}

#[sabi_trait]
pub trait FfiBenchmark: Send + Sync {
    /// {"name", "version", "description", "task", "variant_of": [family, change] | null}.
    fn info(&self) -> FfiResult<RString>;
    fn simulator(&self) -> FfiResult<FfiSimulatorBox>;
    /// Draws from `rng` and returns where the stream stands after.
    fn sample_data_initial_state(&self, rng: FfiRng, x0: RSliceMut<'_, f64>) -> FfiResult<FfiRng>;
    fn step_reward(&self) -> FfiResult<ROption<FfiRewardBox>>;
    #[sabi(last_prefix_field)]
    fn with_substeps(&self, substeps: u64) -> FfiResult<FfiBenchmarkBox>;
}

/// What a plugin library exports: its own name and version, and its plugins of each kind.
#[repr(C)]
#[derive(StableAbi)]
#[sabi(kind(Prefix(prefix_ref = PluginModuleRef)))]
#[sabi(missing_field(panic))]
pub struct PluginModule {
    /// {"crate", "version"} of the plugin library.
    pub library: extern "C" fn() -> FfiResult<RString>,
    pub model_classes: extern "C" fn() -> FfiResult<RVec<FfiModelClassBox>>,
    pub optimizers: extern "C" fn() -> FfiResult<RVec<FfiOptimizerBox>>,
    pub simulators: extern "C" fn() -> FfiResult<RVec<FfiSimulatorClassBox>>,
    #[sabi(last_prefix_field)]
    pub benchmarks: extern "C" fn() -> FfiResult<RVec<FfiBenchmarkBox>>,
}

impl RootModule for PluginModuleRef {
    declare_root_module_statics! {PluginModuleRef}
    const BASE_NAME: &'static str = "mpcfolio_plugin";
    const NAME: &'static str = "mpcfolio_plugin";
    const VERSION_STRINGS: VersionStrings = VersionStrings::new(INTERFACE_VERSION);
}

#[cfg(test)]
mod tests {
    #[test]
    fn root_symbol_is_abi_stables() {
        assert_eq!(
            super::ROOT_SYMBOL,
            abi_stable::library::ROOT_MODULE_LOADER_NAME
        );
    }
}

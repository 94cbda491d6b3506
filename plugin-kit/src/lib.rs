//! mpcfolio's plugin boundary and plugin-author kit.
//!
//! - [`ffi`]: the `abi_stable` interface a plugin library exports (its root module and the
//!   opaque objects behind it).
//! - [`export_plugins!`]: turns a crate's native plugins (`Arc<dyn ModelClass>`, …) into that
//!   interface; build the crate as a `cdylib`.
//! - [`load`]: the host side: finds libraries in plugin directories, checks their interface,
//!   wraps them back into the native traits ([`import`]) and registers them.
//! - [`conformance`]: the checks any plugin can run on itself.
//!
//! A plugin library holds its own copy of this crate and of `mpcfolio-core`; only the types
//! of [`ffi`] cross between them.

#![deny(clippy::undocumented_unsafe_blocks)]

pub mod conformance;
pub mod convert;
pub mod export;
pub mod ffi;
pub mod import;
pub mod load;

pub use abi_stable;
pub use load::{load_dirs, load_file, plugin_dirs, register_all, Library, LoadError};
pub use mpcfolio_core as core;

use mpcfolio_core::plugin::{Benchmark, ModelClass, OptimizerClass, Registry, SimulatorClass};
use std::sync::Arc;

/// Native plugins of each kind, as a library exports them or the host loaded them.
#[derive(Clone, Default)]
pub struct Plugins {
    pub model_classes: Vec<Arc<dyn ModelClass>>,
    pub optimizers: Vec<Arc<dyn OptimizerClass>>,
    pub simulators: Vec<Arc<dyn SimulatorClass>>,
    pub benchmarks: Vec<Arc<dyn Benchmark>>,
}

impl Plugins {
    /// Everything a registry holds, e.g. what a built-in crate's `register` registered.
    pub fn from_registry(registry: &Registry) -> Self {
        Plugins {
            model_classes: registry.model_classes().map(|(c, _)| c.clone()).collect(),
            optimizers: registry.optimizers().map(|(o, _)| o.clone()).collect(),
            simulators: registry.simulators().map(|(s, _)| s.clone()).collect(),
            benchmarks: registry.benchmarks().map(|(b, _)| b.clone()).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.model_classes.len()
            + self.optimizers.len()
            + self.simulators.len()
            + self.benchmarks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Exports a crate's plugins as the root module of its `cdylib`. Either name the plugins of
/// each kind (any kind may be left out; each value is an iterator of `Arc<dyn …>`):
///
/// ```ignore
/// mpcfolio_plugin_kit::export_plugins! {
///     model_classes: [Arc::new(Ridge) as Arc<dyn ModelClass>],
///     benchmarks: my_robots()?,
/// }
/// ```
///
/// or hand over a crate's `register` function: `export_plugins! { register: my_crate::register }`.
/// The expressions run once, on the host's first request, inside a function returning
/// `mpcfolio_core::Result`, so `?` works in them; a panic there is reported, not unwound.
#[macro_export]
macro_rules! export_plugins {
    (register: $f:expr $(,)?) => {
        $crate::__export_plugins! {{
            let mut registry = $crate::core::plugin::Registry::new();
            ($f)(&mut registry)?;
            $crate::Plugins::from_registry(&registry)
        }}
    };
    ($($field:ident : $e:expr),* $(,)?) => {
        $crate::__export_plugins! {
            $crate::Plugins {
                $($field: ::std::iter::IntoIterator::into_iter($e).collect(),)*
                ..::std::default::Default::default()
            }
        }
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __export_plugins {
    ($build:expr) => {
        #[doc(hidden)]
        pub struct __MpcfolioPlugins;

        impl $crate::export::PluginSet for __MpcfolioPlugins {
            const CRATE: &'static str = env!("CARGO_PKG_NAME");
            const VERSION: &'static str = env!("CARGO_PKG_VERSION");
            fn build() -> $crate::core::Result<$crate::Plugins> {
                Ok($build)
            }
            fn cell() -> &'static ::std::sync::OnceLock<::std::result::Result<$crate::Plugins, String>> {
                static CELL: ::std::sync::OnceLock<::std::result::Result<$crate::Plugins, String>> =
                    ::std::sync::OnceLock::new();
                &CELL
            }
        }

        // What `#[abi_stable::export_root_module]` expands to, spelled with `$crate` paths so
        // the plugin crate needs no `abi_stable` dependency of its own (`ffi::ROOT_SYMBOL`).
        #[no_mangle]
        #[allow(non_upper_case_globals)]
        pub static _1as_0lib_1header_0root_bmodule_bloader: $crate::abi_stable::library::LibHeader = {
            pub extern "C" fn erased() -> $crate::abi_stable::library::RootModuleResult {
                $crate::abi_stable::library::__call_root_module_loader(
                    $crate::export::root_module::<__MpcfolioPlugins>,
                )
            }
            // SAFETY: `erased` is the root-module loader abi_stable's own export macro would
            // generate, of the module type named here, so the header describes it truly.
            unsafe {
                $crate::abi_stable::library::LibHeader::from_constructor::<$crate::ffi::PluginModuleRef>(
                    erased,
                    $crate::abi_stable::library::CheckTypeLayout::Yes,
                )
            }
        };
    };
}

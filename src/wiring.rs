//! The one place where the host names concrete plugins: it registers the built-ins.

use mpcfolio_core::plugin::Registry;
use mpcfolio_core::Result;

pub fn registry() -> Result<Registry> {
    let mut registry = Registry::new();
    mpcfolio_benchmarks::register(&mut registry)?;
    mpcfolio_sysid::register(&mut registry)?;
    mpcfolio_optimizers::register(&mut registry)?;
    Ok(registry)
}

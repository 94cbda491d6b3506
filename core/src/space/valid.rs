//! Configurations that their space has checked. Plugin entry points (`ModelClass::fit` and
//! `load`, `OptimizerClass::build`) take a [`ValidConfig`], which only
//! [`ConfigSpace::check`] makes, so no unchecked configuration reaches a plugin; the plugin
//! reads typed values from it without restating the space's ranges.

use super::{ConfigSpace, Configuration, Value};
use crate::{Error, Result};

/// A configuration its space accepted: every name known, exactly the active hyperparameters
/// present, each value of its type and in its domain, no forbidden combination.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidConfig {
    config: Configuration,
}

impl ConfigSpace {
    /// Checks a configuration in its canonical form (`canonical`: values coerced to their
    /// hyperparameter's type, e.g. `false` for the choice `"false"`) and keeps it as one that
    /// plugins accept.
    pub fn check(&self, config: &Configuration) -> Result<ValidConfig> {
        Ok(ValidConfig {
            config: self.canonical(config)?,
        })
    }

    /// The default configuration, which every space accepts.
    pub fn default_valid(&self) -> ValidConfig {
        self.check(&self.default_configuration())
            .expect("a space's default configuration is valid")
    }
}

/// The typed readers' error: the value is absent or of another type, which a configuration of
/// the plugin's own space never is (so it names a configuration checked against another).
fn mistyped(name: &str, want: &str, got: Option<&Value>) -> Error {
    let got = got.map_or("absent".to_string(), |v| format!("{v}"));
    Error::invalid(
        "configuration",
        name,
        format!("expected {want}, got {got} (a configuration of another space?)"),
    )
}

impl ValidConfig {
    pub fn configuration(&self) -> &Configuration {
        &self.config
    }

    pub fn into_configuration(self) -> Configuration {
        self.config
    }

    pub fn get(&self, name: &str) -> Option<&Value> {
        self.config.get(name)
    }

    pub fn int(&self, name: &str) -> Result<i64> {
        match self.get(name) {
            Some(Value::Int(v)) => Ok(*v),
            other => Err(mistyped(name, "an integer", other)),
        }
    }

    /// An integer hyperparameter whose range is non-negative (sizes, horizons, counts).
    pub fn count(&self, name: &str) -> Result<usize> {
        let v = self.int(name)?;
        usize::try_from(v).map_err(|_| mistyped(name, "a non-negative integer", self.get(name)))
    }

    /// A float hyperparameter (an integer one reads as its value).
    pub fn float(&self, name: &str) -> Result<f64> {
        match self.get(name) {
            Some(Value::Float(v)) => Ok(*v),
            Some(Value::Int(v)) => Ok(*v as f64),
            other => Err(mistyped(name, "a number", other)),
        }
    }

    /// A categorical hyperparameter's choice.
    pub fn choice(&self, name: &str) -> Result<&str> {
        match self.get(name) {
            Some(Value::Str(s)) => Ok(s),
            other => Err(mistyped(name, "a choice", other)),
        }
    }

    /// A boolean: a `Bool` value, or a `"true"`/`"false"` choice (the reference's spaces
    /// write booleans as string choices).
    pub fn flag(&self, name: &str) -> Result<bool> {
        match self.get(name) {
            Some(Value::Bool(b)) => Ok(*b),
            Some(Value::Str(s)) if &**s == "true" => Ok(true),
            Some(Value::Str(s)) if &**s == "false" => Ok(false),
            other => Err(mistyped(name, "true or false", other)),
        }
    }

    /// A categorical choice parsed into `T` (an enum whose names are the choices).
    pub fn parsed<T: std::str::FromStr>(&self, name: &str) -> Result<T> {
        let text = self.choice(name)?;
        text.parse()
            .map_err(|_| mistyped(name, std::any::type_name::<T>(), self.get(name)))
    }
}

impl std::ops::Deref for ValidConfig {
    type Target = Configuration;
    fn deref(&self) -> &Configuration {
        &self.config
    }
}

impl serde::Serialize for ValidConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.config.serialize(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::space::Hyperparameter;

    fn space() -> ConfigSpace {
        let mut b = ConfigSpace::builder();
        b.add(Hyperparameter::int("horizon", 5, 25).default(20))
            .add(Hyperparameter::float("lr", 1e-5, 1.0).log().default(1e-3))
            .add(Hyperparameter::categorical("batchnorm", ["false", "true"]).default("false"));
        b.build().unwrap()
    }

    #[test]
    fn check_refuses_what_validate_refuses_and_reads_typed_values() {
        let space = space();
        let bad = space.default_configuration().with("horizon", 40i64);
        let err = space.check(&bad).unwrap_err().to_string();
        assert!(err.contains("horizon") && err.contains("40"), "{err}");
        // The reference writes booleans as bools, ours as string choices: both are read.
        let given = space.default_configuration().with("batchnorm", true);
        let valid = space.check(&given).unwrap();
        assert!(valid.flag("batchnorm").unwrap());
        assert_eq!(valid.count("horizon").unwrap(), 20);
        assert_eq!(valid.float("lr").unwrap(), 1e-3);
        assert_eq!(valid.float("horizon").unwrap(), 20.0);
        // Reading a name the space does not have says so.
        let err = valid.choice("kernel").unwrap_err().to_string();
        assert!(
            err.contains("kernel") && err.contains("another space"),
            "{err}"
        );
        assert!(valid.int("lr").is_err());
    }
}

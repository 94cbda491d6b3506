//! One declaration per plugin: [`hyperparameters!`](crate::hyperparameters) writes a settings
//! struct, its space and its reader from one list, so a hyperparameter's name, range and
//! default are stated once.

use super::ValidConfig;
use crate::Result;

/// A settings field read from a checked configuration.
pub trait FromValid: Sized {
    fn read(config: &ValidConfig, name: &str) -> Result<Self>;
}

impl FromValid for usize {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        config.count(name)
    }
}

impl FromValid for i64 {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        config.int(name)
    }
}

impl FromValid for f64 {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        config.float(name)
    }
}

impl FromValid for bool {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        config.flag(name)
    }
}

impl FromValid for String {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        config.choice(name).map(str::to_string)
    }
}

/// A conditional hyperparameter: `None` while its condition does not hold (a checked
/// configuration then leaves it out).
impl<T: FromValid> FromValid for Option<T> {
    fn read(config: &ValidConfig, name: &str) -> Result<Self> {
        match config.get(name) {
            None => Ok(None),
            Some(_) => T::read(config, name).map(Some),
        }
    }
}

/// Declares a flat space once, as a settings struct whose fields are its hyperparameters:
///
/// ```
/// mpcfolio_core::hyperparameters! {
///     /// A planner's settings.
///     #[derive(Clone, Debug, PartialEq)]
///     pub struct PlannerSettings {
///         horizon: usize = int(5, 30).default(20),
///         /// Noise in units of each control's half-width.
///         sigma: f64 = float(1e-4, 2.0).log().default(1.0),
///         warm_start: bool = categorical(["true", "false"]).default("true"),
///         /// Only for a warm start.
///         shift: Option<usize> = int(0, 5).default(1) if warm_start in ["true"],
///     }
/// }
/// let space = PlannerSettings::space();
/// let settings = PlannerSettings::from_configuration(&space.default_valid()).unwrap();
/// let expected = PlannerSettings { horizon: 20, sigma: 1.0, warm_start: true, shift: Some(1) };
/// assert_eq!(settings, expected);
/// let mut cold = space.default_configuration().with("warm_start", "false");
/// cold.remove("shift");
/// let cold = PlannerSettings::from_configuration(&space.check(&cold).unwrap()).unwrap();
/// assert_eq!(cold.shift, None);
/// ```
///
/// Each `field: type = kind(args)…` is `Hyperparameter::kind("field", args)…` in the space
/// and the field read by [`FromValid`] (usize, i64, f64, bool, String). A trailing
/// `if parent in [values]` makes it active only when `parent` takes one of `values`
/// (`Condition::is_in`); its type is then an `Option`.
#[macro_export]
macro_rules! hyperparameters {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[$field_meta:meta])*
                $field:ident : $ty:ty = $kind:ident ( $($arg:expr),* $(,)? )
                    $( . $method:ident ( $($method_arg:expr),* ) )*
                    $( if $parent:ident in [ $($value:expr),* $(,)? ] )?
            ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        $vis struct $name {
            $( $(#[$field_meta])* pub $field: $ty, )*
        }

        impl $name {
            /// The space these settings come from: each hyperparameter is declared here only.
            pub fn space() -> $crate::space::ConfigSpace {
                let mut b = $crate::space::ConfigSpace::builder();
                $(
                    b.add(
                        $crate::space::Hyperparameter::$kind(stringify!($field), $($arg),*)
                            $( . $method ( $($method_arg),* ) )*
                    );
                )*
                $($(
                    b.condition($crate::space::Condition::is_in(
                        stringify!($field),
                        stringify!($parent),
                        [$($value),*],
                    ));
                )?)*
                b.build()
                    .expect(concat!("the space of ", stringify!($name), " is valid"))
            }

            /// The settings of a configuration that `space()` checked.
            pub fn from_configuration(
                config: &$crate::space::ValidConfig,
            ) -> $crate::Result<Self> {
                Ok($name {
                    $(
                        $field: <$ty as $crate::space::FromValid>::read(
                            config,
                            stringify!($field),
                        )?,
                    )*
                })
            }
        }
    };
}

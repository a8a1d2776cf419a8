//! Closed sets of named values — phases, methods, variants, engines, presets — with one
//! list and one name per value, the same in campaign files, flags, exports, job specs
//! and the database. Parsing and the list of accepted names in error messages are
//! written once here; with the `cli` feature each set is also a `clap::ValueEnum`, so a
//! flag takes the typed value and `--help` lists the names from the same place.

use crate::error::SpecError;

/// A closed set of named values.
pub trait Named: Sized + Copy + PartialEq + 'static {
    /// What the values are, for messages ("phase", "method").
    const WHAT: &'static str;

    /// Every value, in a fixed order.
    fn all() -> &'static [Self];

    /// The value's name.
    fn name(self) -> &'static str;

    /// The value called `name`, or an error that lists every name.
    fn parse(name: &str) -> Result<Self, SpecError> {
        Self::all()
            .iter()
            .copied()
            .find(|v| v.name() == name)
            .ok_or_else(|| SpecError::UnknownName {
                what: Self::WHAT.into(),
                name: name.into(),
                expected: Self::all()
                    .iter()
                    .map(|v| v.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

/// Implements [`Named`] (and, with the `cli` feature, `clap::ValueEnum`) for a type
/// with an `ALL` list and a `name(self)` method.
macro_rules! named {
    ($t:ty, $what:literal) => {
        impl $crate::names::Named for $t {
            const WHAT: &'static str = $what;
            fn all() -> &'static [Self] {
                &<$t>::ALL
            }
            fn name(self) -> &'static str {
                <$t>::name(self)
            }
        }

        #[cfg(feature = "cli")]
        impl clap::ValueEnum for $t {
            fn value_variants<'a>() -> &'a [Self] {
                &<$t>::ALL
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(<$t>::name(*self)))
            }
        }
    };
}
pub(crate) use named;

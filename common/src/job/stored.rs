//! How documents stored before a field's current form are read: the compatibility
//! shims of job specs and results, kept here, apart from the science types, so that
//! those carry one current form each.

use serde::{Deserialize, Deserializer};

use crate::sim::Vec2;
use crate::sweep::{SymmetricDesign, Symmetry};

/// A sweep spec's `symmetric` list, or — in specs stored before it — `mirror: true`
/// (the mirror image only) or `mirror: false` (none).
pub(super) fn symmetries<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Symmetry>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Stored {
        List(Vec<Symmetry>),
        Mirror(bool),
    }
    Ok(match Stored::deserialize(d)? {
        Stored::List(l) => l,
        Stored::Mirror(true) => vec![Symmetry::Mirror],
        Stored::Mirror(false) => Vec::new(),
    })
}

/// A sweep result's `symmetric` list, or — in results stored before it — one `mirror`
/// design object.
pub(super) fn symmetric_designs<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<Vec<SymmetricDesign>, D::Error> {
    #[derive(Deserialize)]
    struct MirrorDesign {
        design: usize,
        #[serde(with = "crate::sim::pair")]
        l1: Vec2,
        #[serde(with = "crate::sim::pair")]
        l2: Vec2,
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Stored {
        List(Vec<SymmetricDesign>),
        Mirror(MirrorDesign),
    }
    Ok(match Stored::deserialize(d)? {
        Stored::List(l) => l,
        Stored::Mirror(m) => vec![SymmetricDesign {
            symmetry: Symmetry::Mirror,
            design: m.design,
            l1: m.l1,
            l2: m.l2,
        }],
    })
}

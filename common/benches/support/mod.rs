//! What the bench binaries share: reading their few flags, and medians.
//!
//! Each bench binary compiles this module and uses some of it.
#![allow(dead_code)]

/// The instruction set named after flag `name`, or `None` when the flag is absent.
///
/// # Panics
/// If the name is not an instruction set's (a bench binary's usage error).
pub fn isa_arg(args: &[String], name: &str) -> Option<goodbody_common::kernel::Isa> {
    use goodbody_common::names::Named;
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            goodbody_common::kernel::Isa::parse(v)
                .unwrap_or_else(|_| panic!("{name} takes an instruction set, got {v}"))
        })
}

/// The whole number after flag `name`, or `default` when the flag is absent.
///
/// # Panics
/// If the value is not a whole number (a bench binary's usage error).
pub fn arg(args: &[String], name: &str, default: usize) -> usize {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name} takes a whole number, got {v}"))
        })
        .unwrap_or(default)
}

/// The median of some timings (the upper one of an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

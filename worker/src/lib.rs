//! The goodbody worker. The lease loop arrives with the coordinator; for now this
//! crate only re-exports the job runners it will drive.

pub use goodbody_common::sweep::sweep_design;

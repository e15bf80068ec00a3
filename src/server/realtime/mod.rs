//! The real-time part: the 500 Hz loop thread (`rt`), the settings hand-off to it
//! (`handoff`), the hub that drains its rings and fans out (`hub`) and the sample frames it
//! sends (`frames`).

pub(crate) mod frames;
pub(crate) mod handoff;
pub(crate) mod hub;
pub(crate) mod rt;

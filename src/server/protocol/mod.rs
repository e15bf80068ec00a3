//! The one-place view of the wire: every JSON message of the HTTP API and the WebSocket stream,
//! re-exported from the API area that owns it (documented in `docs/protocol.md`, mirrored in
//! `web/js/protocol.js`). Each area's `wire` module declares its types, with their derived
//! schemas and golden tests.

#[cfg(test)]
pub(crate) mod golden;

pub use crate::server::analysis::wire::*;
pub use crate::server::http::error::FieldError;
pub use crate::server::live::limits::*;
pub use crate::server::live::wire::*;
pub use crate::server::realtime::frames::*;
pub use crate::server::runs::wire::*;
pub use crate::server::stream::wire::*;
pub use crate::server::sweeps::request::*;
pub use crate::server::sweeps::wire::*;

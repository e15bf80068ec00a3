//! The wire format of the HTTP API and the WebSocket stream: every JSON message is a
//! `Serialize` type in this module (documented in `docs/protocol.md`, mirrored in
//! `web/js/protocol.js`, pinned by the golden tests in `golden`). Handlers and the hub build
//! these; none writes JSON by hand. `request`: errors and request bodies; `http`: answers;
//! `limits`: the limits body; `analysis`: the stability analysis; `samples`: sample columns,
//! frames and CSV; `stream`: the other stream messages; `sweeps`: sweep jobs and recorded studies; the run
//! notebook's messages are re-exported from `server::runs::wire`.

mod analysis;
mod http;
mod limits;
pub(crate) mod request;
mod samples;
mod stream;
mod sweeps;

#[cfg(test)]
pub(crate) mod golden;

pub use crate::server::runs::wire::*;
pub use analysis::*;
pub use http::*;
pub use limits::*;
pub use request::*;
pub use samples::*;
pub use stream::*;
pub use sweeps::*;

//! The frames the hub fans out to WebSocket clients (each serialised once). Shared by the hub,
//! the notebook thread, the sweep jobs and the analysis task, so none of them imports another;
//! no I/O here.

use std::sync::Arc;

/// One frame for the WebSocket clients, serialised once.
#[derive(Debug, Clone)]
pub enum Frame {
    /// A samples batch: each client splices its `missed` count into `columns` with
    /// [`crate::server::protocol::samples_frame`].
    Samples {
        /// Sequence number of the first sample.
        seq0: u64,
        /// Number of samples.
        n: u64,
        /// The JSON of the batch's `SampleColumns`.
        columns: Arc<str>,
    },
    /// Any other complete JSON message.
    Text(Arc<str>),
}

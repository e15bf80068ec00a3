//! Samples on the wire: the 17 columns, the columnar batch (`GET /api/history?format=json` and
//! the `samples` frame), the history CSV rows, and the hub's `Frame` (serialised once, fanned out).

use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};

use std::sync::Arc;

use crate::live::LiveSample;

/// One frame for the WebSocket clients, serialised once.
#[derive(Debug, Clone)]
pub enum Frame {
    /// A samples batch: each client splices its `missed` count into `columns` with
    /// [`samples_frame`].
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

/// One column of a samples frame.
type Column = (&'static str, fn(&LiveSample) -> f64);

/// Every column of a samples frame, in order (every sample key but `seq`).
pub const COLUMNS: [Column; 17] = [
    ("t", |s| s.t),
    ("y_b", |s| s.y_b),
    ("y_b_dot", |s| s.y_b_dot),
    ("q1", |s| s.q[0]),
    ("q2", |s| s.q[1]),
    ("q1_dot", |s| s.q_dot[0]),
    ("q2_dot", |s| s.q_dot[1]),
    ("q1_d", |s| s.q_d[0]),
    ("q2_d", |s| s.q_d[1]),
    ("tau1", |s| s.tau[0]),
    ("tau2", |s| s.tau[1]),
    ("tip_x", |s| s.tip[0]),
    ("tip_y", |s| s.tip[1]),
    ("y_b_twin", |s| s.y_b_twin),
    ("sigma_h12", |s| s.sigma_h12),
    ("clipped", |s| if s.clipped { 1.0 } else { 0.0 }),
    ("jitter_us", |s| s.jitter_us as f64),
];

/// Samples as columns: `{"t": [...], "y_b": [...], ...}`; non-finite values are `null`.
#[derive(Debug, Clone, Copy)]
pub struct Columns<'a>(pub &'a [LiveSample]);

struct ColumnValues<'a>(&'a [LiveSample], fn(&LiveSample) -> f64);

impl Serialize for ColumnValues<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for x in self.0 {
            let v = (self.1)(x);
            // serde_json writes non-finite floats as null; say so explicitly for other formats.
            if v.is_finite() {
                seq.serialize_element(&v)?;
            } else {
                seq.serialize_element(&Option::<f64>::None)?;
            }
        }
        seq.end()
    }
}

impl Serialize for Columns<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(COLUMNS.len()))?;
        for (name, get) in COLUMNS {
            map.serialize_entry(name, &ColumnValues(self.0, get))?;
        }
        map.end()
    }
}

/// A run of samples in columns: the `GET /api/history?format=json` body, and the part of a
/// `samples` frame that is the same for every client.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SampleColumns<'a> {
    /// Sequence number of the first sample (`null` when empty).
    pub seq0: Option<u64>,
    /// Number of samples.
    pub n: usize,
    /// The columns.
    pub cols: Columns<'a>,
}

impl<'a> SampleColumns<'a> {
    /// The columns of `samples`.
    pub fn of(samples: &'a [LiveSample]) -> Self {
        Self {
            seq0: samples.first().map(|s| s.seq),
            n: samples.len(),
            cols: Columns(samples),
        }
    }
}

/// A `samples` frame as one client receives it. The hub serialises [`SampleColumns`] once per
/// batch and [`samples_frame`] splices each client's `missed` in; a test checks the splice
/// equals this type's JSON.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SamplesFrame<'a> {
    /// Always `"samples"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Samples this client missed since its previous frame (it lagged).
    pub missed: u64,
    /// The samples.
    #[serde(flatten)]
    pub samples: SampleColumns<'a>,
}

/// The text of a `samples` frame for a client that missed `missed` samples, from the JSON of
/// the batch's [`SampleColumns`] (`{"seq0":…}`).
pub fn samples_frame(missed: u64, columns_json: &str) -> String {
    let rest = columns_json.strip_prefix('{').unwrap_or(columns_json);
    format!("{{\"type\":\"samples\",\"missed\":{missed},{rest}")
}

/// The CSV header of `GET /api/history`, each column with its unit: the sample number since the
/// server started, the server's simulated time (sample number × DT: never goes back, the Rerun
/// `sim_time` timeline), the run it belongs to (a new one at every restart of `t`), then spec
/// §9's columns and the twin's base displacement.
pub const HISTORY_HEADER: &str = "seq,server_time [s],run,t [s],y_b [m],y_b_dot [m/s],\
q1 [rad],q2 [rad],q1_dot [rad/s],q2_dot [rad/s],tau1 [N m],tau2 [N m],q1_d [rad],q2_d [rad],\
tip_x [m],tip_y [m],y_b_twin [m]";

/// One CSV row of `GET /api/history` (with its newline).
pub fn history_row(s: &LiveSample, out: &mut String) {
    use std::fmt::Write;
    // seq / rate rather than seq · DT: the division is correctly rounded, so 101710 prints 203.42
    let server_time = s.seq as f64 / crate::closed_loop::TICKS_PER_SECOND as f64;
    let _ = write!(out, "{},{server_time},{},", s.seq, s.run);
    let spec = [
        s.t, s.y_b, s.y_b_dot, s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], s.tau[0], s.tau[1],
        s.q_d[0], s.q_d[1], s.tip[0], s.tip[1], s.y_b_twin,
    ];
    crate::experiment::write_csv(&spec, out);
    out.push('\n');
}

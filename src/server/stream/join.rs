//! One client's consecutive `samples` frames joined into one, as text: the hub's batches
//! (≈ 10 samples every 20 ms) go out ≈ 20 samples every 40 ms, spliced column by column from
//! the JSON the hub serialised once, never parsed into numbers or re-serialised.

use std::sync::Arc;
use std::time::Duration;

use crate::server::realtime::frames::{COLUMNS, samples_frame};

/// A joined frame goes out once it holds this many samples …
pub(crate) const JOIN_SAMPLES: u64 = 20;
/// … or this long after its first batch arrived, whichever is first (and before any other
/// message, so the order of samples and events is the hub's).
pub(crate) const JOIN_WAIT: Duration = Duration::from_millis(40);

/// The batches waiting to go out as one `samples` frame.
#[derive(Debug, Default)]
pub(crate) struct Pending {
    /// `missed` of the first batch (a later batch with a gap is never joined).
    missed: u64,
    /// Sequence number of the first sample.
    seq0: u64,
    /// Samples held.
    n: u64,
    /// Each batch's `SampleColumns` JSON, in order.
    batches: Vec<Arc<str>>,
}

impl Pending {
    /// Nothing held.
    pub(crate) fn is_empty(&self) -> bool {
        self.batches.is_empty()
    }

    /// Samples held.
    pub(crate) fn len(&self) -> u64 {
        self.n
    }

    /// Adds a batch; when it does not follow the held ones (a gap: `missed` > 0, or a sequence
    /// jump) the held frame comes back first, to be sent before it.
    pub(crate) fn push(
        &mut self,
        missed: u64,
        seq0: u64,
        n: u64,
        columns: Arc<str>,
    ) -> Option<String> {
        let earlier = if !self.is_empty() && (missed > 0 || seq0 != self.seq0 + self.n) {
            self.take()
        } else {
            None
        };
        if self.is_empty() {
            self.missed = missed;
            self.seq0 = seq0;
            self.n = 0;
        }
        self.n += n;
        self.batches.push(columns);
        earlier
    }

    /// The held batches as one `samples` frame (`None` when nothing is held).
    pub(crate) fn take(&mut self) -> Option<String> {
        let text = match self.batches.as_slice() {
            [] => return None,
            [one] => samples_frame(self.missed, one),
            many => joined(self.missed, self.seq0, self.n, many).unwrap_or_else(|| {
                // Not the hub's layout (cannot happen): send the batches' columns joined by
                // parsing them, which is slower but the same frame.
                parsed(self.missed, self.seq0, self.n, many)
            }),
        };
        self.batches.clear();
        self.n = 0;
        Some(text)
    }
}

/// The text inside each column's brackets in a `SampleColumns` JSON (`{"seq0":…,"n":…,
/// "cols":{"t":[…],…}}`, columns in [`COLUMNS`] order, numbers and `null` only).
fn column_bodies(json: &str) -> Option<[&str; COLUMNS.len()]> {
    const COLS: &str = "\"cols\":{";
    let mut rest = &json[json.find(COLS)? + COLS.len()..];
    let mut out = [""; COLUMNS.len()];
    for (i, (name, _)) in COLUMNS.iter().enumerate() {
        if i > 0 {
            rest = rest.strip_prefix(',')?;
        }
        rest = rest
            .strip_prefix('"')?
            .strip_prefix(name)?
            .strip_prefix("\":[")?;
        let end = rest.find(']')?;
        out[i] = &rest[..end];
        rest = &rest[end + 1..];
    }
    (rest == "}}").then_some(out)
}

/// The frame of `batches` spliced as text; `None` if one is not in the hub's layout.
fn joined(missed: u64, seq0: u64, n: u64, batches: &[Arc<str>]) -> Option<String> {
    let bodies = batches
        .iter()
        .map(|b| column_bodies(b))
        .collect::<Option<Vec<_>>>()?;
    let len: usize = batches.iter().map(|b| b.len()).sum();
    let mut out = String::with_capacity(len + 64);
    use std::fmt::Write;
    let _ = write!(
        out,
        "{{\"type\":\"samples\",\"missed\":{missed},\"seq0\":{seq0},\"n\":{n},\"cols\":{{"
    );
    for (i, (name, _)) in COLUMNS.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push('"');
        out.push_str(name);
        out.push_str("\":[");
        let mut first = true;
        for b in &bodies {
            if !b[i].is_empty() {
                if !first {
                    out.push(',');
                }
                out.push_str(b[i]);
                first = false;
            }
        }
        out.push(']');
    }
    out.push_str("}}");
    Some(out)
}

/// The same frame through `serde_json::Value` (the fallback of [`joined`]).
fn parsed(missed: u64, seq0: u64, n: u64, batches: &[Arc<str>]) -> String {
    use serde_json::{Map, Value};
    let mut cols = Map::new();
    for b in batches {
        let v: Value = serde_json::from_str(b).unwrap_or_default();
        if let Some(c) = v.get("cols").and_then(Value::as_object) {
            for (k, a) in c {
                let dst = cols
                    .entry(k.clone())
                    .or_insert_with(|| Value::Array(vec![]));
                if let (Value::Array(d), Some(a)) = (dst, a.as_array()) {
                    d.extend(a.iter().cloned());
                }
            }
        }
    }
    serde_json::json!({"type": "samples", "missed": missed, "seq0": seq0, "n": n, "cols": cols})
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live::LiveSample;
    use crate::server::realtime::frames::{SampleColumns, SamplesFrame};

    fn sample(seq: u64) -> LiveSample {
        let x = seq as f64;
        LiveSample {
            seq,
            t: x * 0.002,
            y_b: 1e-3 * x,
            y_b_dot: -0.25,
            q: [0.1 * x, 0.2],
            q_dot: [1.0, 2.0],
            tau: [0.5, -0.5],
            q_d: [0.15, 0.25],
            tip: [0.4, 0.3],
            y_b_twin: if seq.is_multiple_of(2) { f64::NAN } else { x },
            sigma_h12: 0.7,
            clipped: seq.is_multiple_of(3),
            jitter_us: seq as f32 * 0.5,
            run: 1,
        }
    }

    fn columns(seqs: std::ops::Range<u64>) -> Arc<str> {
        let batch: Vec<_> = seqs.map(sample).collect();
        serde_json::to_string(&SampleColumns::of(&batch))
            .unwrap()
            .into()
    }

    fn typed(missed: u64, seqs: std::ops::Range<u64>) -> String {
        let batch: Vec<_> = seqs.map(sample).collect();
        serde_json::to_string(&SamplesFrame {
            kind: "samples",
            missed,
            samples: SampleColumns::of(&batch),
        })
        .unwrap()
    }

    #[test]
    fn joined_batches_are_the_frame_of_all_their_samples_byte_for_byte() {
        let mut p = Pending::default();
        assert_eq!(p.push(3, 7, 2, columns(7..9)), None);
        assert_eq!(p.push(0, 9, 1, columns(9..10)), None);
        assert_eq!(p.push(0, 10, 10, columns(10..20)), None);
        assert_eq!(p.len(), 13);
        assert_eq!(p.take().unwrap(), typed(3, 7..20));
        assert!(p.is_empty());
        assert_eq!(p.take(), None);
        // One batch goes out as the hub made it.
        p.push(0, 20, 4, columns(20..24));
        assert_eq!(p.take().unwrap(), typed(0, 20..24));
    }

    #[test]
    fn a_gap_is_never_joined_over() {
        let mut p = Pending::default();
        p.push(0, 7, 2, columns(7..9));
        // The client lagged: 5 samples missed before seq 14.
        assert_eq!(p.push(5, 14, 2, columns(14..16)), Some(typed(0, 7..9)));
        // A sequence jump without a missed count (cannot happen, but is not joined either).
        assert_eq!(p.push(0, 30, 1, columns(30..31)), Some(typed(5, 14..16)));
        assert_eq!(p.take().unwrap(), typed(0, 30..31));
    }

    #[test]
    fn a_batch_not_in_the_hub_layout_is_joined_by_parsing() {
        let mut p = Pending::default();
        p.push(0, 7, 2, columns(7..9));
        // Same content, other spacing and key order.
        let v: serde_json::Value = serde_json::from_str(&columns(9..11)).unwrap();
        p.push(0, 9, 2, serde_json::to_string_pretty(&v).unwrap().into());
        let got: serde_json::Value = serde_json::from_str(&p.take().unwrap()).unwrap();
        let want: serde_json::Value = serde_json::from_str(&typed(0, 7..11)).unwrap();
        assert_eq!(got, want);
    }
}

//! Every large answer goes through here (a job's results, a study, a run with its trace, the
//! CSV downloads, the history): at most [`LARGE_ANSWERS`] in flight (more are answered 429 with
//! `Retry-After`), each a chunked body written a slice at a time from a snapshot the readers
//! share, so memory does not grow with the number of slow readers. It knows nothing of what
//! the answers mean; the areas say how to write their rows.
//!
//! Why a slice at a time and not one `Vec` per answer: a reader that stops reading keeps its
//! body alive until the socket's I/O timeout (30 s); 60 of them each pinned a whole 6.8 MB
//! copy of a 10,000-run job. Now each holds one slice (~[`CHUNK`] bytes) and the permit.

use std::collections::HashMap;
use std::hash::Hash;
use std::ops::Range;
use std::sync::{Arc, Mutex, Weak};
use std::time::{Duration, Instant};

use axum::body::{Body, Bytes};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use tokio::sync::{OnceCell, OwnedSemaphorePermit, Semaphore};

use crate::server::http::error::ApiError;

/// Large answers sent at once; more get 429.
pub const LARGE_ANSWERS: usize = 8;
/// What a refused reader is told to wait [s] (`Retry-After`).
pub const RETRY_AFTER_S: u64 = 1;
/// A body goes out in slices of about this size [bytes].
pub const CHUNK: usize = 64 * 1024;
/// The 429 of a large answer, as the OpenAPI document describes it.
pub const LARGE_429: &str = "Too many large answers (job results, studies, runs, CSV, history) are being sent at once; see Retry-After.";
/// Rows written per look at the snapshot (a job's results are read under its lock).
const ROWS_PER_LOOK: usize = 64;

/// The limit on large answers in flight.
pub struct Large {
    permits: Arc<Semaphore>,
    limit: usize,
}

/// One large answer's place; it goes with the body and is given back when the body is sent
/// or dropped (the client went away).
pub struct Permit(#[allow(dead_code)] OwnedSemaphorePermit);

impl Large {
    /// At most `limit` large answers at once.
    pub fn new(limit: usize) -> Self {
        Self {
            permits: Arc::new(Semaphore::new(limit)),
            limit,
        }
    }

    /// A place for one more large answer, or 429 naming the limit.
    pub fn admit(&self) -> Result<Permit, ApiError> {
        self.permits
            .clone()
            .try_acquire_owned()
            .map(Permit)
            .map_err(|_| ApiError::Saturated {
                what: "large answers (job results, studies, runs, CSV, history)",
                limit: self.limit,
                retry: RETRY_AFTER_S,
            })
    }
}

/// Writes a body piece by piece: each call appends about [`CHUNK`] bytes to `out` and says
/// whether more is to come. `Err` is an internal fault (logged; the body is cut short).
pub trait Producer: Send + 'static {
    /// Appends the next piece to `out`; `false` once this was the last.
    fn fill(&mut self, out: &mut Vec<u8>) -> Result<bool, String>;
}

/// The streamed response: `producer`'s pieces as a chunked body, holding `permit` until the
/// last one is sent (or the client goes away), with `content_type` (and a download name).
pub fn respond(
    permit: Permit,
    content_type: &'static str,
    disposition: Option<String>,
    producer: impl Producer,
) -> Result<Response, ApiError> {
    let pieces = futures_util::stream::unfold(Some((permit, producer)), |state| async move {
        let (permit, mut producer) = state?;
        let mut out = Vec::with_capacity(CHUNK + CHUNK / 4);
        match producer.fill(&mut out) {
            Ok(true) => Some((Ok(Bytes::from(out)), Some((permit, producer)))),
            Ok(false) if out.is_empty() => None,
            Ok(false) => Some((Ok(Bytes::from(out)), None)),
            Err(why) => {
                tracing::error!("internal error writing a large answer: {why}");
                Some((Err(std::io::Error::other(why)), None))
            }
        }
    });
    let mut res = Body::from_stream(pieces).into_response();
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Some(d) = disposition {
        h.insert(
            header::CONTENT_DISPOSITION,
            HeaderValue::from_str(&d).map_err(|e| ApiError::Internal(e.to_string()))?,
        );
    }
    Ok(res)
}

/// A body made of a head, rows `range` written by `write` a few at a time, and a tail.
pub struct Rows<F> {
    head: Option<Vec<u8>>,
    tail: Vec<u8>,
    next: usize,
    end: usize,
    write: F,
}

impl<F> Rows<F>
where
    F: FnMut(Range<usize>, &mut Vec<u8>) -> Result<(), String> + Send + 'static,
{
    /// `head`, then `write(a..b, out)` for consecutive pieces of `range`, then `tail`.
    pub fn new(head: Vec<u8>, range: Range<usize>, tail: Vec<u8>, write: F) -> Self {
        Self {
            head: Some(head),
            tail,
            next: range.start,
            end: range.end.max(range.start),
            write,
        }
    }
}

impl<F> Producer for Rows<F>
where
    F: FnMut(Range<usize>, &mut Vec<u8>) -> Result<(), String> + Send + 'static,
{
    fn fill(&mut self, out: &mut Vec<u8>) -> Result<bool, String> {
        if let Some(head) = self.head.take() {
            out.extend_from_slice(&head);
        }
        while out.len() < CHUNK && self.next < self.end {
            let to = (self.next + ROWS_PER_LOOK).min(self.end);
            (self.write)(self.next..to, out)?;
            self.next = to;
        }
        if self.next < self.end {
            return Ok(true);
        }
        out.append(&mut self.tail);
        Ok(false)
    }
}

/// A JSON answer whose array at top-level `key` is written row by row: `head` is the answer
/// with that array empty; `write` writes the rows of a range (each with [`json_element`]).
/// The bytes are those `serde_json::to_vec` gives for the whole answer.
pub fn json_with_rows<F>(
    head: &impl Serialize,
    key: &str,
    range: Range<usize>,
    write: F,
) -> Result<Rows<F>, ApiError>
where
    F: FnMut(Range<usize>, &mut Vec<u8>) -> Result<(), String> + Send + 'static,
{
    let mut json = serde_json::to_vec(head).map_err(|e| ApiError::Internal(e.to_string()))?;
    let at = empty_array_at(&json, key).ok_or_else(|| {
        ApiError::Internal(format!(
            "a large answer has no empty top-level {key:?} array"
        ))
    })?;
    let tail = json.split_off(at);
    Ok(Rows::new(json, range, tail, write))
}

/// Appends `row` as one element of a JSON array (a comma first unless it is the `first`).
pub fn json_element(row: &impl Serialize, first: bool, out: &mut Vec<u8>) -> Result<(), String> {
    if !first {
        out.push(b',');
    }
    serde_json::to_writer(out, row).map_err(|e| e.to_string())
}

/// A whole body already in memory (shared, not copied), sent in slices.
pub struct Slices(pub Bytes);

impl Producer for Slices {
    fn fill(&mut self, out: &mut Vec<u8>) -> Result<bool, String> {
        let n = self.0.len().min(CHUNK);
        out.extend_from_slice(&self.0.split_to(n));
        Ok(!self.0.is_empty())
    }
}

/// Where the `[]` of top-level `key` in compact JSON `json` ends minus one: the index of its
/// `]` (so rows go in before it). `None` if the object has no such empty array.
fn empty_array_at(json: &[u8], key: &str) -> Option<usize> {
    let quoted = format!("\"{key}\":[]");
    let (mut depth, mut i) = (0usize, 0usize);
    while i < json.len() {
        match json[i] {
            b'{' | b'[' => depth += 1,
            b'}' | b']' => depth = depth.saturating_sub(1),
            b'"' => {
                if depth == 1 && json[i..].starts_with(quoted.as_bytes()) {
                    return Some(i + quoted.len() - 1);
                }
                // Skip the string (escapes included).
                i += 1;
                while i < json.len() && json[i] != b'"' {
                    i += if json[i] == b'\\' { 2 } else { 1 };
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// Snapshots shared by the readers that want the same thing at about the same time: the first
/// loads it, readers arriving within [`FRESH`] of that load wait for it and read the same
/// `Arc`; it is dropped with its last reader. [`Shared::forget`] makes the next reader load
/// afresh (after a change or a delete); [`FRESH`] bounds how stale a shared copy can be when
/// something else changes the thing.
pub struct Shared<K, V> {
    held: Mutex<HashMap<K, Held<V>>>,
}

/// When a snapshot was loaded, and the snapshot while a reader holds it.
type Held<V> = (Instant, Weak<OnceCell<V>>);

/// How long after its load a snapshot is handed to new readers.
pub const FRESH: Duration = Duration::from_secs(2);

impl<K: Eq + Hash + Clone, V> Default for Shared<K, V> {
    fn default() -> Self {
        Self {
            held: Mutex::new(HashMap::new()),
        }
    }
}

impl<K: Eq + Hash + Clone, V> Shared<K, V> {
    /// The snapshot of `key`, loaded by `load` unless another reader is loading it or loaded
    /// it less than [`FRESH`] ago and still holds it.
    pub async fn get<E, Fut>(
        &self,
        key: K,
        load: impl FnOnce() -> Fut,
    ) -> Result<Arc<OnceCell<V>>, E>
    where
        Fut: Future<Output = Result<V, E>>,
    {
        let cell = {
            let mut held = self.held.lock().unwrap_or_else(|e| e.into_inner());
            let now = Instant::now();
            let live = held
                .get(&key)
                .filter(|(at, _)| now.duration_since(*at) < FRESH)
                .and_then(|(_, w)| w.upgrade());
            match live {
                Some(cell) => cell,
                None => {
                    held.retain(|_, (_, w)| w.strong_count() > 0);
                    let cell = Arc::new(OnceCell::new());
                    held.insert(key, (now, Arc::downgrade(&cell)));
                    cell
                }
            }
        };
        cell.get_or_try_init(load).await?;
        Ok(cell)
    }

    /// The next reader of `key` loads it afresh (readers already sending keep theirs).
    pub fn forget(&self, key: &K) {
        self.held
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(key);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(mut p: impl Producer) -> Vec<u8> {
        let mut all = Vec::new();
        loop {
            let mut out = Vec::new();
            let more = p.fill(&mut out).unwrap();
            assert!(
                out.len() <= CHUNK + 64 * 200,
                "a piece of {} bytes",
                out.len()
            );
            all.extend(out);
            if !more {
                return all;
            }
        }
    }

    #[derive(Serialize)]
    struct Answer {
        id: u64,
        note: String,
        nested: serde_json::Value,
        results: Vec<serde_json::Value>,
        after: Option<u32>,
    }

    /// The streamed bytes are the whole answer's, for any split point, including a nested
    /// `"results":[]` and a string that looks like one.
    #[test]
    fn rows_spliced_into_the_answer_give_its_bytes() {
        let rows: Vec<serde_json::Value> = (0..5000)
            .map(|i| serde_json::json!({"i": i, "x": i as f64 / 7.0, "s": "a\"b"}))
            .collect();
        let answer = |results: Vec<serde_json::Value>| Answer {
            id: 3,
            note: "\"results\":[] \\".into(),
            nested: serde_json::json!({"results": []}),
            results,
            after: Some(1),
        };
        for from in [0, 1, 4999, 5000] {
            let whole = serde_json::to_vec(&answer(rows[from..].to_vec())).unwrap();
            let shared = Arc::new(rows.clone());
            let p = json_with_rows(&answer(Vec::new()), "results", from..5000, move |r, out| {
                for i in r {
                    json_element(&shared[i], i == from, out)?;
                }
                Ok(())
            })
            .unwrap();
            assert_eq!(collect(p), whole, "from {from}");
        }
        assert!(empty_array_at(br#"{"a":{"results":[]}}"#, "results").is_none());
    }

    #[test]
    fn slices_give_the_bytes_back() {
        let b: Bytes = (0..200_000u32).map(|i| i as u8).collect::<Vec<_>>().into();
        assert_eq!(collect(Slices(b.clone())), b);
        assert_eq!(collect(Slices(Bytes::new())), b"");
    }

    #[test]
    fn beyond_the_limit_is_429_with_retry_after() {
        let large = Large::new(2);
        let a = large.admit().unwrap();
        let _b = large.admit().unwrap();
        let res = large.admit().err().unwrap().into_response();
        assert_eq!(res.status(), axum::http::StatusCode::TOO_MANY_REQUESTS);
        assert_eq!(res.headers()[header::RETRY_AFTER], "1");
        drop(a);
        assert!(large.admit().is_ok());
    }

    #[tokio::test]
    async fn concurrent_readers_share_one_snapshot_until_forgotten() {
        let shared: Shared<u32, Vec<u8>> = Shared::default();
        let loads = std::sync::atomic::AtomicUsize::new(0);
        let load = || async {
            loads.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            Ok::<_, ()>(vec![1, 2, 3])
        };
        let a = shared.get(7, load).await.unwrap();
        let b = shared.get(7, load).await.unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(loads.load(std::sync::atomic::Ordering::SeqCst), 1);
        shared.forget(&7);
        let c = shared.get(7, load).await.unwrap();
        assert!(!Arc::ptr_eq(&a, &c));
        drop((a, b, c));
        let _d = shared.get(7, load).await.unwrap();
        assert_eq!(loads.load(std::sync::atomic::Ordering::SeqCst), 3);
    }
}

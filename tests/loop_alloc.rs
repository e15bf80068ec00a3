//! The loop thread allocates nothing after start: a counting global allocator counts every
//! allocation made on the thread named `rt-loop` while the server goes through motions,
//! resets, gain and config changes (live and resetting ones), kicks, pause/step/resume and a
//! fault, under every law (for the LQG laws, motions to every hold posture and a reset) — a heap allocation there could take a lock inside the allocator or page-fault.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::http::StatusCode;
use common::{call, start};

struct Counting;

static LOOP_ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Whether this thread is the loop thread; `None` until asked (and while asking).
    static IS_LOOP: Cell<Option<bool>> = const { Cell::new(None) };
}

fn on_loop_thread() -> bool {
    IS_LOOP
        .try_with(|c| match c.get() {
            Some(b) => b,
            None => {
                // Answer "no" while finding out, in case finding out allocates.
                c.set(Some(false));
                let is = std::thread::current().name() == Some("rt-loop");
                c.set(Some(is));
                is
            }
        })
        .unwrap_or(false)
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if on_loop_thread() {
            LOOP_ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller upholds `alloc`'s contract; `layout` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if on_loop_thread() {
            LOOP_ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller upholds `alloc_zeroed`'s contract; `layout` is passed on unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if on_loop_thread() {
            LOOP_ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller upholds `realloc`'s contract (`ptr` came from `System` with
        // `layout`); the arguments are passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller upholds `dealloc`'s contract (`ptr` came from `System` with
        // `layout`); the arguments are passed on unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

async fn ok(app: &axum::Router, method: &str, path: &str, body: Option<&str>) {
    let (s, v, _) = call(app, method, path, body).await;
    if s != StatusCode::OK {
        let (_, st, _) = call(app, "GET", "/api/state", None).await;
        panic!("{method} {path}: {s} {v}; fault: {}", st["fault"]);
    }
}

async fn pause_ms(ms: u64) {
    tokio::time::sleep(Duration::from_millis(ms)).await;
}

/// Everything the loop can be asked to do, including a fault.
async fn workout(app: &axum::Router) {
    ok(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory":"cubic"}"#),
    )
    .await;
    pause_ms(300).await;
    ok(app, "PATCH", "/api/gains", Some(r#"{"kbd": 60}"#)).await;
    ok(
        app,
        "PATCH",
        "/api/config",
        Some(r#"{"mhat": [0.03, 0.005], "quantize": false}"#),
    )
    .await;
    ok(app, "POST", "/api/kick", Some(r#"{"impulse_ns": 0.1}"#)).await;
    pause_ms(300).await;
    ok(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory":"circle"}"#),
    )
    .await;
    pause_ms(300).await;
    // Resets the run (a new filter design).
    ok(app, "PATCH", "/api/config", Some(r#"{"filter_hz": 5}"#)).await;
    // Every law: each switch resets the run; the designs are built off the loop.
    for body in [
        r#"{"law": "lqg"}"#,
        r#"{"law": "lqr_ideal"}"#,
        r#"{"law": "scheduled"}"#,
    ] {
        ok(app, "PATCH", "/api/config", Some(body)).await;
        // Kbd only caps the schedule (the LQG laws ignore it).
        ok(app, "PATCH", "/api/gains", Some(r#"{"kbd": 1000}"#)).await;
        ok(
            app,
            "POST",
            "/api/motion",
            Some(r#"{"trajectory":"cubic"}"#),
        )
        .await;
        pause_ms(200).await;
        ok(app, "POST", "/api/kick", Some(r#"{"impulse_ns": 0.1}"#)).await;
        pause_ms(100).await;
        if body.contains("lqg") || body.contains("lqr_ideal") {
            // Every posture a motion can end in (each with its own LQG design, copied from
            // the hand-off's table): the cubic back once the first has ended at (1, 1), the
            // circle from a reset (which rebuilds the loop on its thread). A motion started
            // mid-motion would jump the reference by up to 1 rad: past 50 N m for the LQR.
            pause_ms(900).await;
            ok(
                app,
                "POST",
                "/api/motion",
                Some(r#"{"trajectory":"cubic"}"#),
            )
            .await;
            pause_ms(200).await;
            ok(app, "POST", "/api/reset", None).await;
            ok(
                app,
                "POST",
                "/api/motion",
                Some(r#"{"trajectory":"circle"}"#),
            )
            .await;
            pause_ms(200).await;
            ok(app, "POST", "/api/reset", None).await;
        }
    }
    ok(app, "PATCH", "/api/config", Some(r#"{"law": "lew_moon"}"#)).await;
    ok(app, "PATCH", "/api/gains", Some(r#"{"kbd": 60}"#)).await;
    ok(app, "POST", "/api/pause", None).await;
    ok(app, "POST", "/api/step", Some(r#"{"ticks": 20}"#)).await;
    ok(app, "POST", "/api/resume", None).await;
    ok(app, "POST", "/api/reset", None).await;
    // A fault: the paper-literal time-delay estimate diverges within 0.1 s.
    ok(app, "PATCH", "/api/config", Some(r#"{"tde": "raw"}"#)).await;
    ok(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory":"cubic"}"#),
    )
    .await;
    pause_ms(600).await;
    let (_, st, _) = call(app, "GET", "/api/state", None).await;
    assert!(!st["fault"].is_null(), "the workout includes a fault: {st}");
    ok(
        app,
        "PATCH",
        "/api/config",
        Some(r#"{"tde": "filtered", "filter_hz": 4, "mhat": [0.028, 0.005], "quantize": true}"#),
    )
    .await;
    ok(app, "POST", "/api/reset", None).await;
    ok(app, "PATCH", "/api/gains", Some(r#"{"kbd": 40}"#)).await;
    // Metrics (4 Hz) and health (1 Hz) reports on the way.
    pause_ms(1200).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_loop_thread_never_allocates_after_start() {
    let srv = start();
    let app = &srv.app;
    // Start-up (thread set-up, histogram, trackers) may allocate; one workout warms up
    // anything lazy in the libraries the loop uses.
    pause_ms(300).await;
    workout(app).await;
    let before = LOOP_ALLOCS.load(Ordering::Relaxed);
    workout(app).await;
    workout(app).await;
    let after = LOOP_ALLOCS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "the loop thread allocated {} times during two workouts",
        after - before
    );
    // The counter does count on the loop thread: it saw start-up.
    assert!(
        before > 0,
        "no allocation counted at all: is the thread named rt-loop?"
    );
    srv.stop().await.unwrap();
}

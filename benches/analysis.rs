//! Benchmarks (divan) of the linear stability analysis: one linearisation, the modes of one
//! matrix, the Kbd limit at one posture, and the full analysis (limit search, both path
//! minima, the motion ends) that `/api/analysis` computes, whose time is printed at the end
//! against issue 22's goal (≤ 10 ms on one core; the live analysis with its root locus in the
//! same proportion to it as before, 41.0 / 32.7).

use std::hint::black_box;
use std::time::Instant;

use active_damping::analysis::{self, LinearLoop, Locus, Request};
use active_damping::settings::Settings;

fn main() {
    divan::main();
    let s = Settings::default();
    let full = Request::default();
    let live = Request {
        locus: Some(Locus::Auto),
        ..Default::default()
    };
    for (name, req, goal) in [
        ("full analysis (limit + both paths)", full, 10.0),
        ("live analysis (+ 61-point locus)", live, 10.0 * 41.0 / 32.7),
    ] {
        // Fastest and mean of 5 rounds of 20 (the fastest is the figure on a busy machine).
        let (mut fastest, mut total) = (f64::INFINITY, 0.0);
        let (rounds, n) = (5, 20);
        for _ in 0..rounds {
            let start = Instant::now();
            for _ in 0..n {
                black_box(analysis::analyze(black_box(&s), &req));
            }
            let ms = start.elapsed().as_secs_f64() * 1e3 / n as f64;
            fastest = fastest.min(ms);
            total += ms;
        }
        let mean = total / rounds as f64;
        println!(
            "{name}: {fastest:.2} ms per analysis fastest round, {mean:.2} ms mean \
             (goal ≤ {goal:.1} ms, one core)"
        );
    }
}

#[divan::bench]
fn linearise(b: divan::Bencher) {
    let s = Settings::default();
    b.bench(|| LinearLoop::at(black_box(&s), [1.0, 1.0]));
}

#[divan::bench]
fn spectral_radius(b: divan::Bencher) {
    let lin = LinearLoop::at(&Settings::default(), [1.0, 1.0]);
    let a = lin.matrix(40.0);
    b.bench(|| analysis::modes::spectral_radius(black_box(&a)));
}

#[divan::bench]
fn modes_with_eigenvectors(b: divan::Bencher) {
    let lin = LinearLoop::at(&Settings::default(), [1.0, 1.0]);
    let a = lin.matrix(40.0);
    b.bench(|| analysis::modes::modes(black_box(&a), &lin.vars));
}

#[divan::bench]
fn kbd_limit_at_one_posture(b: divan::Bencher) {
    let lin = LinearLoop::at(&Settings::default(), [1.0, 1.0]);
    b.bench(|| analysis::kbd_limit(black_box(&lin), 1000.0));
}

#[divan::bench]
fn full_analysis(b: divan::Bencher) {
    let s = Settings::default();
    b.bench(|| analysis::analyze(black_box(&s), &Request::default()));
}

//! Benchmarks (divan) of the linear stability analysis: one linearisation, the modes of one
//! matrix, the Kbd limit at one posture, and the full analysis (limit bisection and both path
//! minima) that `/api/analysis` computes, whose time is printed at the end against the 20 ms
//! budget.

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
    for (name, req) in [
        ("full analysis (limit + both paths)", full),
        ("live analysis (+ 61-point locus)", live),
    ] {
        let n = 20;
        let start = Instant::now();
        for _ in 0..n {
            black_box(analysis::analyze(black_box(&s), &req));
        }
        let ms = start.elapsed().as_secs_f64() * 1e3 / n as f64;
        println!("{name}: {ms:.2} ms per analysis (budget 20 ms, goal ≤ 10 ms, one core)");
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

//! Benchmarks (divan): one plant substep (scalar and a `LANES`-lane batch) in each friction regime
//! (arg 0 moving, 1 holding, 2 resting; see `REGIMES`), one controller tick, and
//! a whole 30 s closed-loop run; then simulated-seconds-per-wall-second figures printed at the
//! end: the scalar run, a `LANES`-lane lockstep batch, and a 400-run sweep on every core.

use std::hint::black_box;
use std::time::Instant;

use active_damping::closed_loop::{ClosedLoop, DT, LoopConfig};
use active_damping::control::{
    Controller, ControllerConfig, Gains, Measurement, Reference, TrajectoryKind,
};
use active_damping::experiment::Experiment;
use active_damping::lockstep;
use active_damping::sim::{
    LANES, LaneLoop, Plant, PlantBatch, PlantParams, PlantState, SUBSTEPS, StateBatch,
};
use active_damping::study::{self, Point};

fn main() {
    divan::main();
    // Side-by-side figures in one process: simulated seconds per wall second.
    let e = Experiment::default();
    // 60 runs (≈ 1.2 s): 8 (0.17 s) moved by ±10 % with the VM host's noise.
    let runs = 60;
    let start = Instant::now();
    for _ in 0..runs {
        black_box(e.run(|_| {}));
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "scalar closed loop (one run, one core, 10 RK4 substeps/tick): {:.0} simulated s per wall s ({} × {} s in {:.3} s; goal ≥ 1500)",
        runs as f64 * e.duration / wall,
        runs,
        e.duration,
        wall
    );
    // Different runs (Kbd 0 … 120, inside the stability limit) in one lane batch, one core.
    println!(
        "lane loop: {} for one lane, {} for {LANES} (chosen at run time)",
        LaneLoop::chosen(1).name(),
        LaneLoop::chosen(LANES).name()
    );
    let lanes: [Experiment; LANES] = std::array::from_fn(|l| {
        let mut x = Experiment::default();
        x.settings.gains.kbd = 120.0 * l as f64 / (LANES - 1) as f64;
        x
    });
    let batches = 2;
    let start = Instant::now();
    for _ in 0..batches {
        black_box(lockstep::run(&lanes, |_, _| {}));
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "batched closed loop ({LANES} lanes in lockstep, one core): {:.0} simulated s per wall s ({} × {LANES} × {} s in {:.3} s)",
        (batches * LANES) as f64 * e.duration / wall,
        batches,
        e.duration,
        wall
    );
    // The sweep: Kbd 0…150 in 400 values of 10 s, on every core.
    let n = 400;
    let points: Vec<Point> = (0..n)
        .map(|i| {
            let kbd = 150.0 * i as f64 / (n - 1) as f64;
            let mut x = Experiment {
                duration: 10.0,
                ..Experiment::default()
            };
            x.settings.gains.kbd = kbd;
            Point::new(i, vec![("kbd".into(), kbd)], x)
        })
        .collect();
    let start = Instant::now();
    black_box(study::run(&points, |_| {}));
    let wall = start.elapsed().as_secs_f64();
    println!(
        "sweep (400 × 10 s, lane batches on {} threads): {:.0} simulated s per wall s ({:.3} s; goal ≥ 6000 on 2 cores)",
        rayon::current_num_threads(),
        n as f64 * 10.0 / wall,
        wall
    );
}

/// Joint rates [rad/s] of the three friction regimes a run passes through: both Coulomb tanh
/// saturated (|q̇| > 20 v_s, the arm moving), one within a quarter of v_s and one not (an arm
/// holding its posture with the encoders' limit cycle, most of a run), and both within a
/// quarter of v_s (at rest). Since every |q̇| below 20 v_s takes the same table form, the last
/// two differ only in the rows they read.
const REGIMES: [(&str, [f64; 2]); 3] = [
    ("moving", [1.0, -0.5]),
    ("holding", [0.01, -0.004]),
    ("resting", [0.001, -0.002]),
];

#[divan::bench(args = [0, 1, 2])]
fn plant_substep(b: divan::Bencher, regime: usize) {
    let p = Plant::new(PlantParams::default());
    let [w1, w2] = REGIMES[regime].1;
    let s = PlantState {
        x: [0.01, 0.4, 0.9].into(),
        v: [0.02, w1, w2].into(),
    };
    b.bench(|| p.rk4(black_box(&s), black_box([0.1, -0.05]), DT / SUBSTEPS as f64));
}

#[divan::bench(args = [0, 1, 2])]
fn plant_substep_batch(b: divan::Bencher, regime: usize) {
    let p = PlantBatch::new(&[PlantParams::default(); LANES]);
    let [w1, w2] = REGIMES[regime].1;
    let s = StateBatch::<LANES> {
        x: [
            [0.01; LANES],
            std::array::from_fn(|l| 0.4 + 0.1 * (l % 4) as f64),
            [0.9; LANES],
        ],
        v: [[0.02; LANES], [w1; LANES], [w2; LANES]],
    };
    let tau = [[0.1; LANES], [-0.05; LANES]];
    b.bench(|| {
        let mut st = black_box(s);
        p.rk4(&mut st, black_box(&tau), DT / SUBSTEPS as f64);
        st
    });
}

#[divan::bench]
fn controller_tick(b: divan::Bencher) {
    let mut c = Controller::new(
        ControllerConfig::default(),
        active_damping::closed_loop::nominal_model(),
        DT,
    );
    let m = Measurement {
        q: [0.4, 0.9],
        qdot: [0.1, 0.2],
        qddot_raw: [3.0, -2.0],
        y: 0.001,
        ydot_raw: 0.01,
    };
    let r = Reference {
        q: [0.41, 0.91],
        qd: [0.1, 0.1],
        qdd: [1.0, 1.0],
    };
    let g = Gains::default();
    b.bench_local(|| c.step(black_box(&m), black_box(&r), black_box(&g)));
}

#[divan::bench]
fn closed_loop_tick(b: divan::Bencher) {
    let mut cl = ClosedLoop::new(LoopConfig::default(), TrajectoryKind::Cubic);
    let g = Gains::default();
    b.bench_local(|| cl.tick(black_box(&g)));
}

#[divan::bench(sample_count = 10)]
fn run_30_s_cubic(b: divan::Bencher) {
    let e = Experiment::default();
    b.bench(|| e.run(|_| {}));
}

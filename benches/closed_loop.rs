//! Benchmarks (divan): one plant substep, one controller tick, and a whole 30 s closed-loop
//! run, whose time gives the simulated-seconds-per-wall-second figure printed at the end.

use std::hint::black_box;
use std::time::Instant;

use active_damping::closed_loop::{ClosedLoop, DT, LoopConfig};
use active_damping::control::{
    Controller, ControllerConfig, Gains, Measurement, Reference, TrajectoryKind,
};
use active_damping::experiment::Experiment;
use active_damping::sim::{Plant, PlantParams, PlantState, SUBSTEPS};

fn main() {
    divan::main();
    // Side-by-side ratio in one process: simulated seconds per wall second of the closed loop.
    let e = Experiment::default();
    let runs = 5;
    let start = Instant::now();
    for _ in 0..runs {
        black_box(e.run(|_| {}));
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "closed loop (plant + twin-free controller, 10 RK4 substeps/tick): {:.0} simulated s per wall s ({} × {} s in {:.3} s)",
        runs as f64 * e.duration / wall,
        runs,
        e.duration,
        wall
    );
}

#[divan::bench]
fn plant_substep(b: divan::Bencher) {
    let p = Plant::new(PlantParams::default());
    let s = PlantState {
        x: [0.01, 0.4, 0.9].into(),
        v: [0.02, 1.0, -0.5].into(),
    };
    b.bench(|| p.rk4(black_box(&s), black_box([0.1, -0.05]), DT / SUBSTEPS as f64));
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

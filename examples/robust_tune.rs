//! Times the robust tuner as `active-damping tune --vary kbd=0:200 --robust 32` runs it (the
//! dashboard's three motions, the default spreads and seed, the simulated-edge scan included),
//! against issue 22's goal of 20 s on 2 cores; prints its answer and the runs it made beside
//! the most the search could make (every point on all its plants).
//!
//! `cargo run --release --no-default-features --example robust_tune [-- REPEATS] [-- TUNE FLAGS…]`

use std::time::Instant;

use active_damping::cli::{Cli, Command, experiment_or_exit};
use active_damping::study::tune;
use clap::Parser;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let repeats: usize = match args.first().and_then(|a| a.parse().ok()) {
        Some(n) => {
            args.remove(0);
            n
        }
        None => 1,
    };
    if args.is_empty() {
        args = ["--vary", "kbd=0:200", "--robust", "32"]
            .map(String::from)
            .to_vec();
    }
    let line = ["active-damping", "tune"]
        .into_iter()
        .map(String::from)
        .chain(args.iter().cloned());
    let Some(Command::Tune(t)) = Cli::parse_from(line).command else {
        unreachable!("a tune command line")
    };
    let mut best = f64::INFINITY;
    for i in 0..repeats {
        // Each repeat tunes a slightly different plant, so the edge cache never answers.
        let mut base = experiment_or_exit(&t.experiment);
        base.settings.base_stiffness += 1e-9 * i as f64;
        let spec = t
            .spec(&base)
            .unwrap_or_else(|(flag, msg)| panic!("{flag}: {msg}"));
        let start = Instant::now();
        let r = tune::tune(&base, &spec, |_, _, _, _| {});
        let wall = start.elapsed().as_secs_f64();
        best = best.min(wall);
        println!(
            "tune {i}: {wall:.2} s on {} threads: {:?}, objective {:?}; {} runs of at most {} (+ {} for the edge scan)",
            rayon::current_num_threads(),
            r.best,
            r.objective_value,
            r.evaluations,
            tune::max_evaluations(&spec),
            r.limit_evaluations
        );
    }
    println!(
        "robust tune `tune {}`: {best:.2} s fastest (goal ≤ 20 s on 2 cores)",
        args.join(" ")
    );
}

//! Times the simulated-edge scan (`study::edge::edges`) of the dashboard's motion set on the
//! rayon pool, against issue 22's goal of 3 s; prints the runs it took and each motion's edge.
//!
//! `cargo run --release --no-default-features --example edge_scan [-- REPEATS]`

use std::time::Instant;

use active_damping::experiment::Experiment;
use active_damping::study::edge;
use active_damping::study::motion::MotionSet;

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3);
    let set = MotionSet::default();
    let mut best = f64::INFINITY;
    for i in 0..repeats {
        // Each repeat scans a slightly different plant, so the edge cache never answers.
        let mut base = Experiment::default();
        base.settings.base_stiffness += 1e-6 * i as f64;
        let start = Instant::now();
        let edges = edge::edges(&base, &set, &|| false).expect("never cancelled");
        let wall = start.elapsed().as_secs_f64();
        best = best.min(wall);
        let found: Vec<String> = edges
            .motions
            .iter()
            .map(|m| {
                format!(
                    "{}: linear {:?}, simulated {:?}",
                    m.motion.name(),
                    m.linear,
                    m.simulated.map(|s| s.kbd)
                )
            })
            .collect();
        println!(
            "edge scan {i}: {} runs in {wall:.3} s on {} threads ({})",
            edges.evaluations,
            rayon::current_num_threads(),
            found.join("; ")
        );
    }
    println!(
        "edge scan of the dashboard motions: {best:.3} s fastest (goal ≤ 3 s on the job pool)"
    );
}

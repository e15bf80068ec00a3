//! Studies from the command line: grids, Monte Carlo (seeded, byte-identical), shards and their
//! merge (equal to the unsharded run), the honest stability limit, the tuner, and exit code 2
//! naming the flag for bad study input.

use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_active-damping"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

fn lines(text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn sorted(text: &str) -> Vec<&str> {
    let mut v: Vec<&str> = text.lines().collect();
    v.sort();
    v
}

#[test]
fn grid_runs_the_cartesian_product_in_order() {
    let text = ok(&run(&[
        "sweep",
        "--trajectory",
        "cubic",
        "--vary",
        "kbd=0:120:4",
        "--vary",
        "kp1=20:40:3",
        "--duration",
        "2.5",
    ]));
    let l = lines(&text);
    assert_eq!(l.len(), 13);
    for (i, line) in l[..12].iter().enumerate() {
        assert_eq!(line["index"], i);
        let kbd = [0.0, 40.0, 80.0, 120.0][i / 3];
        let kp1 = [20.0, 30.0, 40.0][i % 3];
        assert_eq!(line["vary"]["kbd"], kbd);
        assert_eq!(line["vary"]["kp1"], kp1);
        assert_eq!(line["settings"]["kbd"], kbd);
        assert_eq!(line["settings"]["kp"][0], kp1);
        assert!(line.get("param").is_none(), "only 1-D sweeps carry param");
    }
    let s = &l[12];
    assert_eq!(s["summary"], true);
    assert_eq!(s["study"]["kind"], "grid");
    assert_eq!(s["study"]["runs"], 12);
    assert_eq!(s["stability_limits"].as_array().unwrap().len(), 3);
}

#[test]
fn monte_carlo_is_seeded_echoed_and_summarised() {
    let args = |seed: &str| {
        run(&[
            "sweep",
            "--trajectory",
            "cubic",
            "--monte-carlo",
            "6",
            "--spread",
            "base_stiffness=0.2,base_mass=0.1,mhat=0.3,friction_scale=0.5",
            "--seed",
            seed,
            "--duration",
            "2.5",
        ])
    };
    let a = ok(&args("3"));
    assert_eq!(a, ok(&args("3")), "same seed, byte-identical output");
    assert_ne!(a, ok(&args("4")));
    let l = lines(&a);
    assert_eq!(l.len(), 7);
    for line in &l[..6] {
        let k = line["settings"]["base_stiffness"].as_f64().unwrap();
        assert!((0.8 * 38.67..=1.2 * 38.67).contains(&k), "{k}");
        assert_eq!(line["vary"]["base_stiffness"], k, "the sample is echoed");
        let m = line["settings"]["mhat"][0].as_f64().unwrap();
        assert_eq!(line["vary"]["mhat1"], m);
    }
    let s = &l[6];
    assert_eq!(s["study"]["kind"], "monte_carlo");
    assert_eq!(s["study"]["monte_carlo"]["seed"], 3);
    for key in [
        "fraction_diverged",
        "fraction_unstable",
        "fraction_not_settled",
    ] {
        let f = s[key].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f), "{key}");
    }
    let peak = &s["metrics"]["peak_base_excursion_m"];
    let (p50, p95, worst) = (
        peak["p50"].as_f64().unwrap(),
        peak["p95"].as_f64().unwrap(),
        peak["worst"].as_f64().unwrap(),
    );
    assert!(0.0 < p50 && p50 <= p95 && p95 <= worst);
    let max = l[..6]
        .iter()
        .map(|x| x["peak_base_excursion_m"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert_eq!(worst, max);
}

fn shards_merge_to_the_unsharded_output(study: &[&str]) {
    let dir =
        std::env::temp_dir().join(format!("ad-shards-{}-{}", std::process::id(), study.len()));
    std::fs::create_dir_all(&dir).unwrap();
    let whole = ok(&run(study));
    let mut files = Vec::new();
    for i in 0..4 {
        let shard = format!("{i}/4");
        let mut args = study.to_vec();
        args.extend(["--shard", &shard]);
        let text = ok(&run(&args));
        let path = dir.join(format!("shard{i}.jsonl"));
        std::fs::write(&path, text).unwrap();
        files.push(path.display().to_string());
    }
    // Any order of files.
    files.reverse();
    let mut merge = vec!["merge"];
    merge.extend(files.iter().map(|s| s.as_str()));
    let merged = ok(&run(&merge));
    assert_eq!(sorted(&merged), sorted(&whole));
    assert_eq!(merged, whole, "even the order matches");
    // A missing shard is refused.
    let out = run(&merge[..4]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing"));
    // A shard from another build (another engine fingerprint) is refused, and names both.
    let summary: serde_json::Value = serde_json::from_str(whole.lines().last().unwrap()).unwrap();
    let engine = summary["study"]["engine"].as_str().unwrap().to_owned();
    assert!(engine.len() == 16 && engine.chars().all(|c| c.is_ascii_hexdigit()));
    let text = std::fs::read_to_string(&files[0]).unwrap();
    let key = format!("\"engine\":\"{engine}\"");
    assert!(
        text.contains(&key),
        "the shard's summary records the engine"
    );
    std::fs::write(
        &files[0],
        text.replace(&key, "\"engine\":\"0123456789abcdef\""),
    )
    .unwrap();
    let out = run(&merge);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("another build") && err.contains("0123456789abcdef") && err.contains(&engine),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn four_shards_merge_to_the_unsharded_grid() {
    shards_merge_to_the_unsharded_output(&[
        "sweep",
        "--trajectory",
        "cubic",
        "--param",
        "kbd",
        "--from",
        "0",
        "--to",
        "150",
        "--steps",
        "10",
        "--duration",
        "2",
    ]);
}

#[test]
fn four_shards_merge_to_the_unsharded_monte_carlo() {
    shards_merge_to_the_unsharded_output(&[
        "sweep",
        "--trajectory",
        "cubic",
        "--monte-carlo",
        "9",
        "--spread",
        "base_stiffness=0.2,mhat=0.3",
        "--seed",
        "11",
        "--duration",
        "2",
    ]);
}

#[test]
fn not_settling_is_not_instability() {
    // The case: PD only needs 22.5 s to settle, longer than this 20 s run. The old
    // summary called it the stability limit; it is merely "not settled".
    let text = ok(&run(&[
        "sweep",
        "--trajectory",
        "cubic",
        "--param",
        "kbd",
        "--from",
        "0",
        "--to",
        "40",
        "--steps",
        "2",
        "--duration",
        "20",
    ]));
    let l = lines(&text);
    assert_eq!(l[0]["status"], "not_settled");
    assert_eq!(l[0]["stability"], "stable");
    let s = &l[2];
    assert_eq!(s["first_not_settled"], 0.0);
    assert!(s.get("stability_limit").is_none(), "{s}");
}

#[test]
fn bad_study_input_exits_2_naming_the_flag() {
    let cases: &[(&[&str], &str)] = &[
        (&["sweep", "--vary", "kbd=0:1"], "--vary"),
        (&["sweep", "--vary", "nope=0:1:2"], "--vary"),
        (&["sweep", "--vary", "kbd=-5:1:2"], "--vary"),
        (
            &["sweep", "--vary", "kbd=0:1:2", "--vary", "kbd=0:1:2"],
            "--vary",
        ),
        (&["sweep"], "--vary"),
        (&["sweep", "--monte-carlo", "4"], "--spread"),
        (
            &["sweep", "--monte-carlo", "4", "--spread", "kbd=1.5"],
            "--spread",
        ),
        (
            &["sweep", "--monte-carlo", "4", "--spread", "base_mass=0.99"],
            "--spread",
        ),
        (
            &["sweep", "--monte-carlo", "0", "--spread", "kbd=0.1"],
            "--monte-carlo",
        ),
        (
            &["sweep", "--vary", "kbd=0:1:2", "--shard", "4/4"],
            "--shard",
        ),
        (
            &["tune", "--vary", "kbd=0:100", "--margin", "1.5"],
            "--margin",
        ),
        (&["tune", "--vary", "kbd=0:100:2"], "--vary"),
        (&["merge"], "FILES"),
    ];
    for (args, flag) in cases {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: does not name {flag}: {err}");
        assert!(out.stdout.is_empty(), "{args:?} printed to stdout");
    }
}

#[test]
fn tune_respects_the_margin_below_the_linear_limit_at_the_end_posture() {
    let text = ok(&run(&[
        "tune",
        "--trajectory",
        "cubic",
        "--vary",
        "kbd=0:200:5",
        "--rounds",
        "1",
        "--duration",
        "6",
        "--margin",
        "0.2",
        "--objective",
        "rms_base",
    ]));
    let r: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(r["tuned"], true);
    let limit = r["limit"]["limit"]["kbd"]
        .as_f64()
        .expect("a limit below 400");
    // The linear analysis at the cubic's end posture (1, 1), as `analyze` reports it.
    assert_eq!(r["limit"]["limit"]["source"], "linear_analysis");
    assert_eq!(
        r["limit"]["limit"]["posture"],
        serde_json::json!([1.0, 1.0])
    );
    let analysis: serde_json::Value =
        serde_json::from_str(ok(&run(&["analyze"])).lines().last().unwrap()).unwrap();
    assert_eq!(r["limit"]["limit"]["kbd"], analysis["kbd_limit"]);
    let kbd_max = r["limit"]["kbd_max"].as_f64().unwrap();
    assert!((kbd_max - 0.8 * limit).abs() < 1e-9);
    let best = r["best"]["kbd"].as_f64().unwrap();
    assert!(best <= kbd_max + 1e-9, "{best} > {kbd_max}");
    assert_eq!(
        r["settings"]["kbd"], best,
        "the settings echo is the best point's"
    );
    // Two rounds of five points; the simulated edge scan is counted apart. The best sits at
    // the cap, so round 1 spans [best − step, best], whose ends round 0 ran already: 5 + 3.
    assert!(
        (kbd_max - best).abs() < 1e-9,
        "best {best} at the cap {kbd_max}"
    );
    assert_eq!(r["evaluations"], 8);
    assert!(r["limit_evaluations"].as_u64().unwrap() > 0);
    assert!(
        r["explanation"]
            .as_str()
            .unwrap()
            .contains("below the limit")
    );
}

#[test]
fn tune_without_kbd_needs_no_limit() {
    let text = ok(&run(&[
        "tune",
        "--trajectory",
        "cubic",
        "--vary",
        "kp1=20:40:3",
        "--rounds",
        "1",
        "--duration",
        "3",
        "--objective",
        "peak",
        "--max-tau",
        "20",
    ]));
    let r: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    let kp1 = r["best"]["kp1"].as_f64().unwrap();
    assert!((20.0..=40.0).contains(&kp1));
    assert!(r["limit"]["limit"].is_null());
    // Round 0: 20, 30, 40; the best, 20, is at the range's end, so round 1 is 20, 25, 30, of
    // which only 25 is new: 3 + 1 runs.
    assert_eq!(kp1, 20.0);
    assert_eq!(r["evaluations"], 4);
    assert!(r["max_abs_tau_Nm"].as_f64().unwrap() <= 20.0);
    assert_eq!(
        r["objective_value"], r["peak_base_excursion_m"],
        "the objective is the nominal run's peak"
    );
    // Robust: the p95 over four Monte Carlo plants per point, each plant run one evaluation.
    let text = ok(&run(&[
        "tune",
        "--trajectory",
        "cubic",
        "--vary",
        "kp1=20:40:3",
        "--rounds",
        "0",
        "--duration",
        "3",
        "--objective",
        "peak",
        "--robust",
        "4",
        "--seed",
        "5",
    ]));
    let r: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(r["robust_runs"], 4);
    // Staged: the three nominal runs and two plants of each (9), then the best-looking point
    // on its other two plants (11); with four plants the p95 is the slowest, so each other
    // point, already no faster on one plant than that answer, stops there.
    assert_eq!(r["evaluations"], 3 + 3 * 2 + 2);
    assert!(r["objective_value"].as_f64().unwrap() > 0.0);
}

#[test]
fn every_point_runs_on_the_dashboard_cycle_by_default() {
    let text = ok(&run(&["sweep", "--vary", "kp1=20:40:2", "--duration", "4"]));
    let l = lines(&text);
    assert_eq!(l.len(), 3);
    for line in &l[..2] {
        let m = line["motions"].as_array().expect("each motion's metrics");
        let names: Vec<&str> = m.iter().map(|x| x["motion"].as_str().unwrap()).collect();
        assert_eq!(names, ["cubic@0,0", "cubic@1,1", "circle@0,0"]);
        assert!(m.iter().all(|x| x.get("settling_time_s").is_some()));
    }
    // One motion named: the lines are as before.
    let text = ok(&run(&[
        "sweep",
        "--vary",
        "kp1=20:40:2",
        "--duration",
        "4",
        "--motions",
        "cubic@1,1",
    ]));
    let l = lines(&text);
    assert!(l[0].get("motions").is_none());
    assert_eq!(l[0]["settings"]["start_q"], serde_json::json!([1.0, 1.0]));
    let out = run(&["sweep", "--vary", "kp1=20:40:2", "--motions", "line@0,0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--motions"));
}

/// `analyze --edges`: the simulated Kbd edges of the dashboard's motions (what `GET /api/edges`
/// serves) beside the linear analysis; the return cubic binds, in simulation, below its linear
/// limit (the encoder's limit cycle from Kbd ≈ 77).
#[test]
fn analyze_edges_gives_the_dashboard_motions_simulated_edges() {
    let v: serde_json::Value =
        serde_json::from_str(ok(&run(&["analyze", "--edges"])).lines().last().unwrap()).unwrap();
    assert!(
        v["kbd_limit"].is_number(),
        "the analysis is still there: {v}"
    );
    let edges = &v["edges"];
    let b = &edges["binding"];
    assert_eq!(b["motion"], "cubic@1,1", "{edges}");
    assert_eq!(b["source"], "simulated", "{edges}");
    let (sim, lin) = (
        b["kbd"].as_f64().unwrap(),
        edges["motions"][1]["linear"].as_f64().unwrap(),
    );
    assert!(
        sim < lin && sim > 60.0,
        "return cubic: simulated {sim}, linear {lin}"
    );
    // without the flag, no scan and no key
    let plain: serde_json::Value =
        serde_json::from_str(ok(&run(&["analyze"])).lines().last().unwrap()).unwrap();
    assert!(plain.get("edges").is_none());
}

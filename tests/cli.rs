//! The binary's command line: `simulate` output contract, CSV export, `sweep`, and exit code
//! 2 with a message naming the flag for every invalid input.

use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_active-damping"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("binary runs")
}

fn last_json(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().expect("some stdout");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("last line is not JSON ({e}): {line}"))
}

/// Every stdout line of a successful run, as JSON.
fn json_lines(out: &Output) -> Vec<serde_json::Value> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn simulate_prints_metrics_json_last() {
    let out = run(&["simulate", "--duration", "5", "--kbd", "40"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = last_json(&out);
    for key in [
        "status",
        "diverged_at_s",
        "settling_time_s",
        "peak_base_excursion_m",
        "rms_base_after_motion_m",
        "rms_track_err_rad",
        "max_track_err_rad",
        "base_damped_freq_rad_s",
        "base_zeta_logdec",
        "max_tip_dev_from_circle_m",
        "rms_tip_dev_from_circle_m",
        "max_abs_tau_Nm",
    ] {
        assert!(m.get(key).is_some(), "missing key {key} in {m}");
    }
    assert_eq!(m["settings"]["kbd"], 40.0);
    assert_eq!(m["settings"]["trajectory"], "cubic");
}

#[test]
fn csv_has_spec_columns_at_500_hz() {
    let dir = std::env::temp_dir().join(format!("ad-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.csv");
    let out = run(&[
        "simulate",
        "--duration",
        "2",
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,y_b,y_b_dot,q1,q2,q1_dot,q2_dot,tau1,tau2,q1_d,q2_d,tip_x,tip_y"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 1001);
    assert!(rows.iter().all(|r| r.len() == 13));
    assert_eq!(rows[0][0], 0.0);
    assert!((rows[500][0] - 1.0).abs() < 1e-12);
    assert!((rows[1000][9] - 1.0).abs() < 1e-12, "q1_d ends at 1 rad");
}

#[test]
fn divergence_is_reported_not_a_crash() {
    let out = run(&["simulate", "--tde", "raw", "--kbd", "0", "--duration", "5"]);
    assert!(out.status.success());
    let m = last_json(&out);
    assert_eq!(m["status"], "diverged");
    assert!(m["diverged_at_s"].as_f64().unwrap() < 1.5);
    assert!(String::from_utf8_lossy(&out.stderr).contains("diverged"));
}

#[test]
fn sweep_prints_one_line_per_value_and_a_summary() {
    let out = run(&[
        "sweep",
        "--param",
        "kbd",
        "--from",
        "0",
        "--to",
        "40",
        "--steps",
        "3",
        "--duration",
        "20",
    ]);
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 4);
    let values: Vec<f64> = lines[..3]
        .iter()
        .map(|l| l["value"].as_f64().unwrap())
        .collect();
    assert_eq!(values, [0.0, 20.0, 40.0]);
    let summary = &lines[3];
    assert_eq!(summary["summary"], true);
    assert_eq!(summary["best_value"], 40.0);
    // PD-only needs 22.5 s to settle, longer than this 20 s run: the first not to settle, but
    // stable (the stability limit is trace-judged, apart from settling).
    assert_eq!(summary["first_not_settled"], 0.0);
    assert!(summary.get("stability_limit").is_none(), "{summary}");
}

#[test]
fn invalid_input_exits_2_naming_the_flag() {
    let cases: &[(&[&str], &str)] = &[
        (&["simulate", "--kbd", "-1"], "kbd"),
        (&["simulate", "--kbd", "NaN"], "kbd"),
        (&["simulate", "--kbd", "inf"], "kbd"),
        (&["simulate", "--kbd", "1e9"], "kbd"),
        (&["simulate", "--kp", "30"], "kp"),
        (&["simulate", "--kd", "0.8,x"], "kd"),
        (&["simulate", "--trajectory", "square"], "trajectory"),
        (&["simulate", "--filter-order", "9"], "filter-order"),
        (&["simulate", "--filter-hz", "0"], "filter-hz"),
        (&["simulate", "--duration", "-3"], "duration"),
        (&["simulate", "--mhat", "0,0.005"], "mhat"),
        (&["simulate", "--tde", "magic"], "tde"),
        (&["simulate", "--no-such-flag"], "no-such-flag"),
        (
            &[
                "sweep", "--param", "kbd", "--from", "-5", "--to", "10", "--steps", "3",
            ],
            "--from",
        ),
        (
            &[
                "sweep", "--param", "kbd", "--from", "0", "--to", "10", "--steps", "0",
            ],
            "steps",
        ),
    ];
    for (args, flag) in cases {
        let out = run(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(flag),
            "{args:?}: message does not name {flag}: {err}"
        );
        assert!(out.stdout.is_empty(), "{args:?} printed to stdout");
    }
}

/// The echo's value of every setting: all of `settings::FIELDS`, each equal to `want`'s.
fn assert_echoes_every_setting(echo: &serde_json::Value, want: &serde_json::Value) {
    for f in &active_damping::settings::FIELDS {
        assert!(
            echo.get(f.name).is_some(),
            "the echo misses setting {}: {echo}",
            f.name
        );
        assert_eq!(echo[f.name], want[f.name], "setting {}", f.name);
    }
}

#[test]
fn simulate_echoes_every_setting_including_what_ifs() {
    let out = run(&[
        "simulate",
        "--duration",
        "1",
        "--base-mass",
        "5",
        "--friction-scale",
        "0.5",
        "--base-damping",
        "2",
        "--damping",
        "off",
        "--torque-limit",
        "3",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = last_json(&out);
    let mut want = active_damping::settings::Settings {
        base_mass: 5.0,
        friction_scale: 0.5,
        base_damping: 2.0,
        ..Default::default()
    };
    want.gains.damping = false;
    want.controller.torque_limit = Some(3.0);
    let want = want.to_json();
    assert_echoes_every_setting(&m["settings"], &want);
    assert_eq!(m["settings"]["duration_s"], 1.0);
}

#[test]
fn sweep_varies_any_numeric_setting_and_echoes_all() {
    let out = run(&[
        "sweep",
        "--param",
        "base-stiffness",
        "--from",
        "30",
        "--to",
        "50",
        "--steps",
        "2",
        "--duration",
        "1",
        "--kbd",
        "20",
    ]);
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 3);
    for (line, k) in lines[..2].iter().zip([30.0, 50.0]) {
        assert_eq!(line["param"], "base_stiffness");
        let mut want = active_damping::settings::Settings {
            base_stiffness: k,
            ..Default::default()
        };
        want.gains.kbd = 20.0;
        let want = want.to_json();
        assert_echoes_every_setting(&line["settings"], &want);
    }
    // A pair element, and an integer setting that needs whole steps.
    let out = run(&[
        "sweep",
        "--param",
        "kp2",
        "--from",
        "20",
        "--to",
        "30",
        "--steps",
        "2",
        "--duration",
        "0.5",
    ]);
    assert!(out.status.success());
    let first: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().next().unwrap()).unwrap();
    assert_eq!(first["settings"]["kp"], serde_json::json!([30.0, 20.0]));
    let out = run(&[
        "sweep",
        "--param",
        "filter-order",
        "--from",
        "1",
        "--to",
        "2",
        "--steps",
        "3",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = run(&[
        "sweep", "--param", "tde", "--from", "1", "--to", "2", "--steps", "2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--param"));
}

#[test]
fn start_q_runs_the_return_cubic_and_is_checked() {
    let out = run(&[
        "simulate",
        "--duration",
        "3",
        "--start-q",
        "1,1",
        "--csv",
        "/dev/stdout",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = last_json(&out);
    assert_eq!(m["settings"]["start_q"], serde_json::json!([1.0, 1.0]));
    // the first CSV row holds (1,1); the desired path ends at (0,0)
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with('{'))
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let (first, last) = (&rows[0], rows.last().unwrap());
    assert_eq!((first[3], first[4]), (1.0, 1.0), "q at t = 0");
    assert_eq!((last[9], last[10]), (0.0, 0.0), "q_d at the end");
    // One posture range for `--start-q` and `analyze --posture`; the message names the flag.
    for (cmd, flag, q) in [
        ("simulate", "--start-q", "9,1"),
        ("analyze", "--posture", "1,3.2"),
    ] {
        let bad = run(&[cmd, flag, q]);
        assert_eq!(bad.status.code(), Some(2), "{cmd} {flag} {q}");
        let stderr = String::from_utf8_lossy(&bad.stderr);
        assert!(stderr.contains(flag) && stderr.contains("±π"), "{stderr}");
    }
}

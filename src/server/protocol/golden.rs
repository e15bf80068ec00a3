//! Golden JSON: one test per message type, so a change of the wire format is deliberate, and
//! the check that `web/js/protocol.js` names the same keys. The run notebook's goldens are in
//! `server::runs::wire`, with its types.

use super::*;
use crate::closed_loop::DT;
use crate::control::TrajectoryKind;
use crate::live::{Event, Fault, LiveSample, LoopHealth, MetricsReport};
use crate::settings::{FIELDS, Group, Settings};
use serde_json::Value;

use crate::live::{Improvement, Jitter, RunKind};
use crate::metrics::MetricsTracker;
use serde_json::json;

fn sample(seq: u64) -> LiveSample {
    LiveSample {
        seq,
        t: 0.5,
        y_b: 0.001,
        y_b_dot: -0.25,
        q: [0.1, 0.2],
        q_dot: [1.0, 2.0],
        q_d: [0.15, 0.25],
        tau: [0.5, -0.5],
        tip: [0.4, 0.3],
        y_b_twin: f64::NAN,
        sigma_h12: 1.25,
        clipped: true,
        jitter_us: 12.5,
        run: 2,
    }
}

fn fault() -> Fault {
    Fault {
        t: 0.1,
        reason: "|τ| exceeded 50 N m",
        settings: Settings::default(),
    }
}

/// The default settings, as the wire writes them.
pub(crate) fn default_settings_json() -> Value {
    json!({"kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd": 40.0, "damping": true,
               "tde": "filtered", "damping_sign": "flipped", "h12_arg": "qd", "filter_hz": 4.0,
               "filter_order": 3, "mhat": [0.028, 0.005], "torque_limit": null,
               "law": "lew_moon", "lqg_base": 1e7, "lqg_base_rate": 1e6, "lqg_joint": 1e4,
               "lqg_torque": 1.0, "schedule_margin": 0.2, "quantize": true,
               "base_stiffness": 38.67, "base_mass": 4.0, "base_damping": 1.35,
               "friction_scale": 1.0, "shaper": "off", "shaper_wd": null, "shaper_zeta": null,
               "settling_band_abs_mm": 1.0})
}

fn hello(rerun_url: Option<&str>) -> StreamMsg {
    let s = Settings::default();
    StreamMsg::Hello(Hello {
        gains: s.view(Group::Gains),
        config: s.view(Group::Config),
        limits: Limits::new(),
        paused: false,
        motion: None,
        motion_start_t: None,
        fault: None,
        rerun_url: rerun_url.map(String::from),
        seq: Some(3),
    })
}

fn msg(e: &Event) -> Value {
    serde_json::from_str(&StreamMsg::of_event(e, |h| h).to_text()).unwrap()
}

#[test]
fn history_csv_is_the_spec_csv_plus_the_twin_with_units_sample_number_and_run() {
    // The spec's columns in its order, each with a unit, after seq, server time and run.
    let names: Vec<&str> = HISTORY_HEADER
        .split(',')
        .map(|c| c.split(" [").next().unwrap())
        .collect();
    assert_eq!(
        names.join(","),
        format!(
            "seq,server_time,run,{},y_b_twin",
            crate::experiment::CSV_HEADER
        )
    );
    assert!(
        HISTORY_HEADER
            .split(',')
            .filter(|c| !matches!(*c, "seq" | "run"))
            .all(|c| c.ends_with(']')),
        "{HISTORY_HEADER}"
    );
    let mut out = String::new();
    history_row(&sample(1000), &mut out);
    assert_eq!(
        out,
        "1000,2,2,0.5,0.001,-0.25,0.1,0.2,1,2,0.5,-0.5,0.15,0.25,0.4,0.3,NaN\n"
    );
}

#[test]
fn samples_frame_golden() {
    let batch = [sample(7), sample(8)];
    let cols = serde_json::to_string(&SampleColumns::of(&batch)).unwrap();
    let text = samples_frame(3, &cols);
    let v: Value = serde_json::from_str(&text).unwrap();
    let typed = serde_json::to_value(SamplesFrame {
        kind: "samples",
        missed: 3,
        samples: SampleColumns::of(&batch),
    })
    .unwrap();
    assert_eq!(v, typed);
    assert_eq!(v["type"], "samples");
    assert_eq!(v["missed"], 3);
    assert_eq!(v["seq0"], 7);
    assert_eq!(v["n"], 2);
    assert_eq!(v["cols"]["t"], json!([0.5, 0.5]));
    assert_eq!(v["cols"]["q2_d"], json!([0.25, 0.25]));
    assert_eq!(v["cols"]["y_b_twin"], json!([null, null]));
    assert_eq!(v["cols"]["clipped"], json!([1.0, 1.0]));
    let keys: Vec<&str> = v["cols"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    let mut want: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    want.sort();
    assert_eq!(keys, want);
    let empty = serde_json::to_value(SampleColumns::of(&[])).unwrap();
    assert_eq!(empty["seq0"], Value::Null);
    assert_eq!(empty["n"], 0);
}

#[test]
fn event_frames_golden() {
    let s = Settings::default();
    assert_eq!(
        msg(&Event::Gains {
            settings: s,
            seq: 5,
            t: 0.01
        }),
        json!({"type": "event", "kind": "gains", "seq": 5, "t": 0.01,
                   "gains": {"kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd": 40.0, "damping": true}})
    );
    let mut config = default_settings_json();
    for k in ["kp", "kd", "kbd", "damping"] {
        config.as_object_mut().unwrap().remove(k);
    }
    assert_eq!(
        msg(&Event::Config {
            settings: s,
            reset: true,
            seq: 6,
            t: 0.0
        }),
        json!({"type": "event", "kind": "config", "config": config, "reset": true, "seq": 6, "t": 0.0})
    );
    assert_eq!(
        msg(&Event::MotionStart {
            motion: TrajectoryKind::Cubic,
            seq: 9,
            t: 1.0,
            duration: 2.0,
            from: [0.0, 0.0],
            hold: [1.0, 1.0],
        }),
        json!({"type": "event", "kind": "motion_start", "motion": "cubic", "seq": 9, "t": 1.0, "duration": 2.0, "hold": [1.0, 1.0]})
    );
    assert_eq!(
        msg(&Event::MotionEnd {
            motion: TrajectoryKind::Circle,
            t: 3.0
        }),
        json!({"type": "event", "kind": "motion_end", "motion": "circle", "t": 3.0})
    );
    assert_eq!(
        msg(&Event::Reset { seq: 11 }),
        json!({"type": "event", "kind": "reset", "seq": 11, "t": 0.0})
    );
    assert_eq!(
        msg(&Event::Paused {
            paused: true,
            t: 2.0
        }),
        json!({"type": "event", "kind": "paused", "t": 2.0})
    );
    assert_eq!(
        msg(&Event::Paused {
            paused: false,
            t: 2.0
        }),
        json!({"type": "event", "kind": "resumed", "t": 2.0})
    );
    assert_eq!(
        msg(&Event::Kick {
            impulse_ns: 0.05,
            seq: 12,
            t: 4.0
        }),
        json!({"type": "event", "kind": "kick", "impulse_ns": 0.05, "t": 4.0})
    );
    assert_eq!(
        msg(&Event::Fault(fault())),
        json!({"type": "event", "kind": "fault",
                   "fault": {"t": 0.1, "reason": "|τ| exceeded 50 N m", "settings": default_settings_json()}})
    );
}

#[test]
fn metrics_and_loop_golden() {
    let live = MetricsTracker::new(2.0, None, DT).report(false);
    let report = MetricsReport {
        motion: Some(TrajectoryKind::Cubic),
        motion_start_t: Some(1.0),
        t_motion_s: 0.5,
        run: Some(RunKind::Kick),
        run_start_t: Some(1.25),
        t_run_s: 0.25,
        live,
        twin: live,
        improvement_pct: Improvement {
            settling_time: None,
            rms_base: Some(10.0),
            peak: None,
        },
    };
    let v = msg(&Event::Metrics(report));
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    assert_eq!(
        keys,
        [
            "improvement_pct",
            "live",
            "motion",
            "motion_start_t",
            "run",
            "run_start_t",
            "t_motion_s",
            "t_run_s",
            "twin",
            "type"
        ]
    );
    assert_eq!(v["type"], "metrics");
    assert_eq!(v["run"], "kick");
    assert_eq!(v["run_start_t"], 1.25);
    assert_eq!(v["live"], serde_json::to_value(live).unwrap());
    assert_eq!(
        v["improvement_pct"],
        json!({"settling_time": null, "rms_base": 10.0, "peak": null})
    );

    let h = LoopHealth {
        rate_hz: 500.0,
        ticks: 10,
        overruns: 1,
        sim_time_s: 0.02,
        realtime_factor: 1.0,
        jitter_us: Jitter {
            p50: 1.0,
            p99: 2.0,
            max: 3.0,
        },
        dropped: 0,
        clients: 0,
        refused_clients: 0,
        paused: false,
    };
    let v: Value = serde_json::from_str(
        &StreamMsg::of_event(&Event::Health(h), |h| LoopHealth {
            clients: 2,
            refused_clients: 5,
            dropped: 4,
            ..h
        })
        .to_text(),
    )
    .unwrap();
    assert_eq!(
        v,
        json!({"type": "loop", "rate_hz": 500.0, "ticks": 10, "overruns": 1, "sim_time_s": 0.02,
                   "realtime_factor": 1.0, "jitter_us": {"p50": 1.0, "p99": 2.0, "max": 3.0},
                   "dropped": 4, "clients": 2, "refused_clients": 5, "paused": false})
    );
}

#[test]
fn hello_state_and_limits_golden() {
    let hello = hello(Some("http://127.0.0.1:9090/"));
    let v: Value = serde_json::from_str(&hello.to_text()).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    assert_eq!(
        keys,
        [
            "config",
            "fault",
            "gains",
            "limits",
            "motion",
            "motion_start_t",
            "paused",
            "rerun_url",
            "seq",
            "type"
        ]
    );
    assert_eq!(v["type"], "hello");

    let l = serde_json::to_value(Limits::new()).unwrap();
    assert_eq!(
        l["gains"]["kbd"],
        json!({"name": "kbd", "min": 0.0, "max": 1000.0, "unit": "1/s", "step": 1.0, "paper": 40.0})
    );
    assert_eq!(l["gains"]["kp"]["paper"], json!([30.0, 30.0]));
    assert_eq!(l["config"]["torque_limit"]["paper"], Value::Null);
    assert_eq!(l["config"]["filter_order"]["paper"], json!(3));
    assert_eq!(l["config"].as_object().unwrap().len(), 16);
    assert_eq!(l["enums"]["shaper"], json!(["off", "zv", "zvd", "ei"]));
    assert_eq!(l["enums"]["tde"], json!(["filtered", "raw"]));
    assert_eq!(l["enums"]["trajectory"], json!(["cubic", "circle"]));
    assert_eq!(l["paper"]["kbd_paper_literal"], 300.0);
    assert_eq!(l["defaults"], default_settings_json());
    assert_eq!(l["dt"], 0.002);
    assert_eq!(
        l["studies"],
        json!({"duration_s": 20.0, "margin": 0.2, "rounds": 4, "max_rounds": 20,
               "spreads": {"base_stiffness": 0.2, "base_mass": 0.1, "mhat": 0.3, "friction_scale": 0.5},
               "max_runs": 10000, "max_sim_seconds": 500000.0})
    );
    assert_eq!(l["impulse_ns"]["max"], 5.0);

    let st = serde_json::to_value(State::new(Some(sample(4)), None, true)).unwrap();
    assert_eq!(
        st,
        json!({"seq": 4, "tick": 4, "t": 0.5, "y_b": 0.001, "y_b_dot": -0.25, "q": [0.1, 0.2],
                   "q_dot": [1.0, 2.0], "q_d": [0.15, 0.25], "tau": [0.5, -0.5], "tip": [0.4, 0.3],
                   "y_b_twin": null, "sigma_h12": 1.25, "clipped": true, "fault": null, "paused": true})
    );
    let st = serde_json::to_value(State::new(None, Some(fault()), false)).unwrap();
    assert_eq!(st["seq"], Value::Null);
    assert_eq!(st["fault"]["settings"], default_settings_json());
    assert_eq!(st.as_object().unwrap().len(), 3);
}

/// `export const NAME = Object.freeze([...])` or `({...})` in web/js/protocol.js: the
/// quoted strings inside (the values, for an object).
pub(crate) fn js_list(js: &str, name: &str) -> Vec<String> {
    let start = js
        .find(&format!("export const {name} = Object.freeze("))
        .unwrap_or_else(|| panic!("web/js/protocol.js has no {name}"));
    let body = &js[start..];
    let end = body.find(");").expect("closing );");
    let body = &body[..end];
    let body = &body[body.find(['[', '{']).unwrap()..];
    let mut out = Vec::new();
    let mut rest = body;
    while let Some(a) = rest.find('"') {
        let b = rest[a + 1..].find('"').unwrap() + a + 1;
        let before = rest[..a].trim_end();
        // In an object, a key is followed by ':'; keep only the values.
        let after = rest[b + 1..].trim_start();
        if !after.starts_with(':') || before.ends_with(':') {
            out.push(rest[a + 1..b].to_string());
        }
        rest = &rest[b + 1..];
    }
    out
}

/// The sorted keys of an object.
pub(crate) fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    k
}

/// `v`, sorted.
pub(crate) fn sorted(mut v: Vec<String>) -> Vec<String> {
    v.sort();
    v
}

#[test]
fn web_protocol_js_keys_match_the_server() {
    let js = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/web/js/protocol.js"))
        .unwrap();
    let cols: Vec<String> = COLUMNS.iter().map(|c| c.0.to_string()).collect();
    assert_eq!(js_list(&js, "SAMPLE_KEYS"), cols, "SAMPLE_KEYS");
    let group = |g| -> Vec<String> {
        FIELDS
            .iter()
            .filter(|f| f.group == g)
            .map(|f| f.name.to_string())
            .collect()
    };
    assert_eq!(
        js_list(&js, "GAINS_KEYS"),
        group(Group::Gains),
        "GAINS_KEYS"
    );
    assert_eq!(
        js_list(&js, "CONFIG_KEYS"),
        group(Group::Config),
        "CONFIG_KEYS"
    );

    let s = Settings::default();
    let hello = hello(None);
    let hello: Value = serde_json::from_str(&hello.to_text()).unwrap();
    assert_eq!(
        sorted(js_list(&js, "HELLO_KEYS")),
        keys(&hello),
        "HELLO_KEYS"
    );
    let live = MetricsTracker::new(2.0, None, DT).report(false);
    let metrics = msg(&Event::Metrics(MetricsReport {
        motion: None,
        motion_start_t: None,
        t_motion_s: 0.0,
        run: None,
        run_start_t: None,
        t_run_s: 0.0,
        live,
        twin: live,
        improvement_pct: Improvement {
            settling_time: None,
            rms_base: None,
            peak: None,
        },
    }));
    assert_eq!(
        sorted(js_list(&js, "METRICS_KEYS")),
        keys(&metrics),
        "METRICS_KEYS"
    );
    let health = msg(&Event::Health(LoopHealth::default()));
    assert_eq!(
        sorted(js_list(&js, "LOOP_KEYS")),
        keys(&health),
        "LOOP_KEYS"
    );

    let analysis = serde_json::to_value(StreamMsg::Analysis(Box::new(analysis_body()))).unwrap();
    let mut analysis_keys = keys(&analysis);
    analysis_keys.retain(|k| k != "type");
    assert_eq!(
        sorted(js_list(&js, "ANALYSIS_KEYS")),
        analysis_keys,
        "ANALYSIS_KEYS"
    );

    let types = [
        hello["type"].clone(),
        metrics["type"].clone(),
        health["type"].clone(),
        analysis["type"].clone(),
        msg(&Event::Reset { seq: 0 })["type"].clone(),
        json!("samples"),
        serde_json::to_value(StreamMsg::Notebook(NotebookMsg::example())).unwrap()["type"].clone(),
        serde_json::to_value(StreamMsg::Sweep(sweep_progress())).unwrap()["type"].clone(),
        serde_json::to_value(StreamMsg::Edges(crate::server::analysis::wire::EdgesMsg {
            computing: true,
            edges: None,
        }))
        .unwrap()["type"]
            .clone(),
    ];
    let mut types: Vec<String> = types
        .iter()
        .map(|t| t.as_str().unwrap().to_string())
        .collect();
    types.sort();
    assert_eq!(sorted(js_list(&js, "MSG")), types, "MSG");

    let events = [
        Event::Gains {
            settings: s,
            seq: 0,
            t: 0.0,
        },
        Event::Config {
            settings: s,
            reset: false,
            seq: 0,
            t: 0.0,
        },
        Event::MotionStart {
            motion: TrajectoryKind::Cubic,
            seq: 0,
            t: 0.0,
            duration: 1.0,
            from: [0.0, 0.0],
            hold: [0.0, 0.0],
        },
        Event::MotionEnd {
            motion: TrajectoryKind::Cubic,
            t: 0.0,
        },
        Event::Reset { seq: 0 },
        Event::Paused {
            paused: true,
            t: 0.0,
        },
        Event::Paused {
            paused: false,
            t: 0.0,
        },
        Event::Kick {
            impulse_ns: 0.0,
            seq: 0,
            t: 0.0,
        },
        Event::Fault(fault()),
    ];
    let kinds: Vec<String> = events
        .iter()
        .map(|e| msg(e)["kind"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(sorted(js_list(&js, "EVENT")), sorted(kinds), "EVENT");
}

fn analysis_body() -> AnalysisBody {
    let settings = Settings::default();
    AnalysisBody {
        analysis: crate::analysis::analyze(
            &settings,
            &crate::analysis::Request {
                locus: Some(crate::analysis::Locus::Grid(crate::analysis::LocusGrid {
                    from: 0.0,
                    to: 100.0,
                    n: 3,
                })),
                ..Default::default()
            },
        ),
        settings,
    }
}

#[test]
fn analysis_message_golden() {
    let v = serde_json::to_value(StreamMsg::Analysis(Box::new(analysis_body()))).unwrap();
    assert_eq!(v["type"], "analysis");
    assert_eq!(v["posture"], json!([1.0, 1.0]));
    assert_eq!(v["stable"], true);
    assert_eq!(v["settings"], Settings::default().to_json());
    let base = &v["base_mode"];
    for k in [
        "z",
        "magnitude",
        "s",
        "freq_rad_s",
        "damped_freq_rad_s",
        "zeta",
        "kind",
        "base_participation",
    ] {
        assert!(base.get(k).is_some(), "base_mode.{k}");
    }
    assert_eq!(base["kind"], "base");
    let along = &v["kbd_limit_along"];
    for k in ["cubic", "circle", "cubic_posture", "circle_posture"] {
        assert!(along.get(k).is_some(), "kbd_limit_along.{k}");
    }
    let locus = v["locus"].as_array().unwrap();
    assert_eq!(locus.len(), 3);
    for k in ["kbd", "spectral_radius", "poles", "base_mode"] {
        assert!(locus[0].get(k).is_some(), "locus[].{k}");
    }
    assert!(v["assumptions"].as_str().unwrap().contains("Coulomb"));
}

fn sweep_progress() -> SweepProgress {
    SweepProgress {
        id: 2,
        kind: JobKind::Grid,
        status: JobStatus::Running,
        progress: Progress { done: 8, total: 16 },
        results: 8,
    }
}

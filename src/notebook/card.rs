//! The experiment card: one self-contained HTML file per run (no scripts, no external styles
//! or fonts) with its settings, the metrics table, inline SVG plots of y_b against the
//! damping-off baseline and of the joints, and the `active-damping simulate …` command that
//! reproduces it headless (generated from the settings table by `experiment::simulate_command`).

use std::fmt::Write;

use super::record::{Source, Trace};
use super::store::StoredRun;
use crate::experiment::simulate_command;
use crate::live::Improvement;
use crate::metrics::Metrics;
use crate::settings::{FIELDS, Settings};

/// Escapes text for HTML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A short description of the run's gains: `Kbd 40, Kp 30/30, Kd 0.8/0.6` (+ `damping off`).
pub fn gains_label(s: &Settings) -> String {
    let g = &s.gains;
    let mut l = format!(
        "Kbd {}, Kp {}/{}, Kd {}/{}",
        g.kbd, g.kp[0], g.kp[1], g.kd[0], g.kd[1]
    );
    if !g.damping {
        l.push_str(", damping off");
    }
    l
}

fn opt(x: Option<f64>, scale: f64, digits: usize) -> String {
    x.filter(|v| v.is_finite())
        .map_or_else(|| "—".into(), |v| format!("{:.*}", digits, v * scale))
}

struct MetricRow {
    name: &'static str,
    unit: &'static str,
    get: fn(&Metrics) -> Option<f64>,
    scale: f64,
    digits: usize,
    improvement: fn(&Improvement) -> Option<f64>,
}

fn none(_: &Improvement) -> Option<f64> {
    None
}

/// A setting's value as the command line spells it (pairs `a, b`, strings bare).
fn shown(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Array(a) => a.iter().map(shown).collect::<Vec<_>>().join(", "),
        serde_json::Value::Null => "off".into(),
        other => other.to_string(),
    }
}

const METRIC_ROWS: &[MetricRow] = &[
    MetricRow {
        name: "settling time (5 %)",
        unit: "s",
        get: |m| m.settling_time_s,
        scale: 1.0,
        digits: 2,
        improvement: |i| i.settling_time,
    },
    MetricRow {
        name: "peak base excursion",
        unit: "mm",
        get: |m| Some(m.peak_base_excursion_m),
        scale: 1e3,
        digits: 2,
        improvement: |i| i.peak,
    },
    MetricRow {
        name: "RMS base after motion",
        unit: "mm",
        get: |m| m.rms_base_after_motion_m,
        scale: 1e3,
        digits: 3,
        improvement: |i| i.rms_base,
    },
    MetricRow {
        name: "damped frequency",
        unit: "rad/s",
        get: |m| m.base_damped_freq_rad_s,
        scale: 1.0,
        digits: 3,
        improvement: none,
    },
    MetricRow {
        name: "ζ (log decrement)",
        unit: "",
        get: |m| m.base_zeta_logdec,
        scale: 1.0,
        digits: 4,
        improvement: none,
    },
    MetricRow {
        name: "RMS tracking error q1",
        unit: "mrad",
        get: |m| Some(m.rms_track_err_rad[0]),
        scale: 1e3,
        digits: 2,
        improvement: none,
    },
    MetricRow {
        name: "RMS tracking error q2",
        unit: "mrad",
        get: |m| Some(m.rms_track_err_rad[1]),
        scale: 1e3,
        digits: 2,
        improvement: none,
    },
    MetricRow {
        name: "max |τ|",
        unit: "N m",
        get: |m| Some(m.max_abs_tau_nm),
        scale: 1.0,
        digits: 3,
        improvement: none,
    },
    MetricRow {
        name: "max tip deviation (circle)",
        unit: "mm",
        get: |m| m.max_tip_dev_from_circle_m,
        scale: 1e3,
        digits: 2,
        improvement: none,
    },
];

/// One line of a plot.
struct Series<'a> {
    label: &'a str,
    color: &'a str,
    dash: bool,
    y: Vec<f64>,
}

/// Round step for about `n` ticks over `span`.
fn nice_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(1e-12);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// An inline SVG line plot of `series` over `t`; `scale` converts the values to `unit`.
fn plot(title: &str, unit: &str, scale: f64, t: &[f64], series: &[Series<'_>]) -> String {
    const W: f64 = 720.0;
    const H: f64 = 260.0;
    const L: f64 = 64.0;
    const R: f64 = 12.0;
    const T: f64 = 28.0;
    const B: f64 = 36.0;
    let t0 = t.first().copied().unwrap_or(0.0);
    let t1 = t.last().copied().unwrap_or(1.0).max(t0 + 1e-9);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for v in s.y.iter().filter(|v| v.is_finite()) {
            lo = lo.min(v * scale);
            hi = hi.max(v * scale);
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    if hi - lo < 1e-12 {
        (lo, hi) = (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    let (lo, hi) = (lo - pad, hi + pad);
    let x = |tv: f64| L + (tv - t0) / (t1 - t0) * (W - L - R);
    let y = |v: f64| T + (hi - v) / (hi - lo) * (H - T - B);
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" height="{H}" role="img" aria-label="{title}" font-family="sans-serif" font-size="11">"##
    );
    let _ = write!(
        s,
        r##"<rect x="{L}" y="{T}" width="{}" height="{}" fill="#fff" stroke="#bbb"/>"##,
        W - L - R,
        H - T - B
    );
    let _ = write!(
        s,
        r##"<text x="{L}" y="16" font-size="13" font-weight="bold">{}</text>"##,
        esc(title)
    );
    let ys = nice_step(hi - lo, 5.0);
    let mut v = (lo / ys).ceil() * ys;
    while v <= hi {
        let yy = y(v);
        let _ = write!(
            s,
            r##"<line x1="{L}" x2="{}" y1="{yy:.1}" y2="{yy:.1}" stroke="#eee"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
            W - R,
            L - 4.0,
            yy + 4.0,
            trim(v, ys)
        );
        v += ys;
    }
    let ts = nice_step(t1 - t0, 8.0);
    let mut tv = (t0 / ts).ceil() * ts;
    while tv <= t1 + 1e-9 {
        let xx = x(tv);
        let _ = write!(
            s,
            r##"<line x1="{xx:.1}" x2="{xx:.1}" y1="{T}" y2="{}" stroke="#eee"/><text x="{xx:.1}" y="{}" text-anchor="middle">{}</text>"##,
            H - B,
            H - B + 14.0,
            trim(tv, ts)
        );
        tv += ts;
    }
    let _ = write!(
        s,
        r##"<text x="{}" y="{}" text-anchor="middle">time since the motion started [s]</text><text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle">{} [{}]</text>"##,
        (L + W - R) / 2.0,
        H - 6.0,
        (T + H - B) / 2.0,
        (T + H - B) / 2.0,
        esc(title),
        esc(unit)
    );
    for (k, se) in series.iter().enumerate() {
        let mut d = String::new();
        let mut pen = false;
        for (tv, v) in t.iter().zip(&se.y) {
            if v.is_finite() {
                let _ = write!(
                    d,
                    "{}{:.1},{:.1}",
                    if pen { "L" } else { "M" },
                    x(*tv),
                    y(v * scale)
                );
                pen = true;
            } else {
                pen = false;
            }
        }
        let dash = if se.dash {
            r#" stroke-dasharray="5 3""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r##"<path d="{d}" fill="none" stroke="{}" stroke-width="1.4"{dash}/>"##,
            se.color
        );
        let lx = L + 10.0 + 150.0 * k as f64;
        let _ = write!(
            s,
            r##"<line x1="{lx}" x2="{}" y1="{}" y2="{}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"##,
            lx + 18.0,
            T + 12.0,
            T + 12.0,
            se.color,
            lx + 22.0,
            T + 16.0,
            esc(se.label)
        );
    }
    s.push_str("</svg>");
    s
}

/// A tick label with as many decimals as the step needs.
fn trim(v: f64, step: f64) -> String {
    let digits = (-step.log10().floor()).max(0.0) as usize;
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    format!("{v:.digits$}")
}

/// The `simulate` command that reproduces a motion run: its trajectory, duration, start
/// posture (`--start-q`) and every setting at its start.
pub fn reproduce_command(r: &super::record::RunRecord) -> String {
    simulate_command(r.motion, r.duration_s, Some(r.start_q), &r.settings)
}

/// The card of `run` (which must carry its trace).
pub fn render(run: &StoredRun) -> String {
    let r = &run.record;
    let empty = Trace::default();
    let trace = run.trace.as_ref().unwrap_or(&empty);
    let col = |n: &str| trace.column(n).unwrap_or_default();
    let t = col("t");
    let title = format!(
        "Run {} — {} — {}",
        run.id,
        r.direction,
        gains_label(&r.settings)
    );
    let mut h = String::with_capacity(64 * 1024);
    let _ = write!(
        h,
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width">
<title>{}</title>
<style>
body {{ font: 14px/1.4 system-ui, sans-serif; margin: 24px auto; max-width: 760px; color: #222; }}
h1 {{ font-size: 20px; }} h2 {{ font-size: 16px; margin-top: 28px; }}
table {{ border-collapse: collapse; margin: 8px 0; }}
td, th {{ border: 1px solid #ccc; padding: 3px 8px; text-align: right; }}
th {{ background: #f4f4f4; }} td:first-child, th:first-child {{ text-align: left; }}
code, pre {{ background: #f6f6f6; padding: 2px 4px; }} pre {{ padding: 8px; white-space: pre-wrap; word-break: break-all; }}
.warn {{ color: #a05a00; }} .muted {{ color: #666; }}
</style></head><body>
<h1>{}</h1>
<p class="muted">Recorded {} ({}), {:.2} s, ended: {}. active-damping {} run notebook.</p>
"#,
        esc(&title),
        esc(&title),
        esc(&r.started_at),
        match r.source {
            Source::Live => "live loop",
            Source::Simulate => "headless simulate",
        },
        r.duration_s,
        esc(&serde_json::to_value(r.end)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default()),
        env!("CARGO_PKG_VERSION"),
    );
    if !run.note.is_empty() || !run.tags.is_empty() {
        let _ = writeln!(
            h,
            "<p><b>Note:</b> {}<br><b>Tags:</b> {}</p>",
            esc(&run.note).replace('\n', "<br>"),
            esc(&run.tags.join(", "))
        );
    }
    if let Some(f) = &r.fault {
        let _ = writeln!(
            h,
            r#"<p class="warn"><b>Fault</b> at {:.3} s: {}</p>"#,
            f.t_s,
            esc(&f.reason)
        );
    }
    h.push_str("<h2>Metrics</h2>\n<table><tr><th>metric</th><th>live (damping as set)</th><th>baseline (damping off)</th><th>improvement</th></tr>\n");
    let live_settled = !r.did_not_settle();
    for m in METRIC_ROWS {
        let (lv, tv) = ((m.get)(&r.live), (m.get)(&r.twin));
        // A run that never settled has no settling time (the tracker's is only "so far").
        let settling = std::ptr::eq(m, &METRIC_ROWS[0]);
        let lv_text = if settling && !live_settled {
            "did not settle".to_string()
        } else {
            opt(lv, m.scale, m.digits)
        };
        let tv_text = if settling && r.twin.status != crate::metrics::Status::Settled {
            "did not settle".to_string()
        } else {
            opt(tv, m.scale, m.digits)
        };
        // The improvement the server defines (lower is better): settling, peak, RMS only.
        let imp = (m.improvement)(&r.improvement_pct)
            .filter(|x| x.is_finite())
            .map_or_else(String::new, |x| format!("{x:.1} %"));
        let unit = if m.unit.is_empty() {
            String::new()
        } else {
            format!(" [{}]", m.unit)
        };
        let _ = writeln!(
            h,
            "<tr><td>{}{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(m.name),
            esc(&unit),
            lv_text,
            tv_text,
            if settling && !live_settled {
                String::new()
            } else {
                imp
            }
        );
    }
    let _ = writeln!(
        h,
        "<tr><td>status</td><td>{:?}</td><td>{:?}</td><td></td></tr></table>",
        r.live.status, r.twin.status
    );
    h.push_str("<h2>Base displacement</h2>\n");
    h.push_str(&plot(
        "y_b",
        "mm",
        1e3,
        &t,
        &[
            Series {
                label: "y_b (live)",
                color: "#1f6fd1",
                dash: false,
                y: col("y_b"),
            },
            Series {
                label: "y_b baseline (damping off)",
                color: "#999",
                dash: true,
                y: col("y_b_twin"),
            },
        ],
    ));
    h.push_str("\n<h2>Joints</h2>\n");
    h.push_str(&plot(
        "q",
        "rad",
        1.0,
        &t,
        &[
            Series {
                label: "q1",
                color: "#c0392b",
                dash: false,
                y: col("q1"),
            },
            Series {
                label: "q1 desired",
                color: "#c0392b",
                dash: true,
                y: col("q1_d"),
            },
            Series {
                label: "q2",
                color: "#27ae60",
                dash: false,
                y: col("q2"),
            },
            Series {
                label: "q2 desired",
                color: "#27ae60",
                dash: true,
                y: col("q2_d"),
            },
        ],
    ));
    h.push('\n');
    h.push_str(&plot(
        "τ",
        "N m",
        1.0,
        &t,
        &[
            Series {
                label: "τ1",
                color: "#8e44ad",
                dash: false,
                y: col("tau1"),
            },
            Series {
                label: "τ2",
                color: "#d35400",
                dash: false,
                y: col("tau2"),
            },
        ],
    ));
    h.push_str(
        "\n<h2>Settings</h2>\n<table><tr><th>setting</th><th>value</th><th>default</th></tr>\n",
    );
    let v = r.settings.to_json();
    let d = Settings::default().to_json();
    for f in &FIELDS {
        let unit = f
            .domain
            .limit()
            .map_or(String::new(), |l| format!(" [{}]", l.unit));
        let mark = if v[f.name] != d[f.name] {
            " <b>*</b>"
        } else {
            ""
        };
        let _ = writeln!(
            h,
            "<tr><td>{}{}</td><td>{}{mark}</td><td>{}</td></tr>",
            f.name,
            esc(&unit),
            esc(&shown(&v[f.name])),
            esc(&shown(&d[f.name]))
        );
    }
    h.push_str("</table>\n<h2>Reproduce headless</h2>\n");
    let mut caveats = Vec::new();
    if r.kind == crate::live::RunKind::Kick {
        h.push_str("<p class=\"warn\">A base kick: <code>simulate</code> has no kick, so this run has no headless command.</p>\n");
    } else {
        let cmd = reproduce_command(r);
        let _ = writeln!(h, "<pre><code>{}</code></pre>", esc(&cmd));
        if !r.start.is_at_rest_at(r.start_q) {
            caveats.push(format!(
                "this run started from q = ({:.3}, {:.3}) rad with y_b = {:.3} mm, not at rest at {} like a headless run, so the headless numbers will differ",
                r.start.q[0],
                r.start.q[1],
                r.start.y_b * 1e3,
                super::record::posture_label(r.start_q)
            ));
        }
    }
    if let Some(at) = r.settings_changed_at_s {
        caveats.push(format!(
            "a setting changed {at:.2} s into the run; the command uses the settings at the start"
        ));
    }
    if caveats.is_empty() && r.kind != crate::live::RunKind::Kick {
        let _ = writeln!(
            h,
            "<p class=\"muted\">The run started at rest at {}, as the headless run of the command does: it gives the same settings, start posture, trajectory and duration.</p>",
            esc(&super::record::posture_label(r.start_q))
        );
    } else {
        for c in caveats {
            let _ = writeln!(h, "<p class=\"warn\">Note: {}.</p>", esc(&c));
        }
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Experiment;
    use crate::notebook::headless::HeadlessRecorder;

    #[test]
    fn the_card_is_one_file_with_plots_numbers_and_the_command() {
        let exp = Experiment {
            duration: 4.0,
            ..Default::default()
        };
        let mut rec = HeadlessRecorder::new(&exp);
        let report = exp.run(|s| rec.push(s));
        let (record, trace) = rec.finish(&report);
        let run = StoredRun {
            id: 7,
            note: "<script>alert(1)</script>".into(),
            tags: vec!["a".into()],
            record,
            trace: Some(trace),
        };
        let html = render(&run);
        assert!(html.starts_with("<!doctype html>"));
        assert_eq!(html.matches("<svg").count(), 3);
        assert!(
            !html.contains("<script"),
            "no scripts, and the note is escaped"
        );
        assert!(
            !html.contains("src=") && !html.contains("href="),
            "nothing external"
        );
        assert!(html.contains("&lt;script&gt;"));
        assert!(html.contains(&format!(
            "{:.2}",
            run.record.live.peak_base_excursion_m * 1e3
        )));
        assert!(html.contains("active-damping simulate --trajectory cubic --duration 4"));
    }

    #[test]
    fn a_return_cubic_that_never_settled_says_so_and_its_command_has_its_start() {
        let exp = Experiment {
            duration: 2.0,
            start_q: Some([1.0, 1.0]),
            ..Default::default()
        };
        let (_, record, trace) = crate::notebook::headless::record(&exp);
        assert!(record.did_not_settle(), "2 s is too short to settle");
        assert_eq!(record.direction, "cubic (1,1) → (0,0)");
        let run = StoredRun {
            id: 8,
            note: String::new(),
            tags: vec![],
            record,
            trace: Some(trace),
        };
        let html = render(&run);
        assert!(html.contains("cubic (1,1) → (0,0)"));
        assert!(
            html.contains("<td>did not settle</td>"),
            "the settling cell"
        );
        assert!(html.contains(" --start-q 1,1 "));
        assert!(run.record.csv_comment(8).contains("did not settle"));
    }
}

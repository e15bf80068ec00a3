//! `merge FILES…`: shard outputs back into exactly the unsharded output — the run lines in
//! index order, byte for byte as the shards printed them, and the summary recomputed over all
//! of them. Refuses shards of different studies, missing or repeated shards and runs.

use serde_json::Value;

use super::output::Row;
use super::shard::Shard;
use super::summary::{StudyInfo, summarize};

/// Merges the contents of shard outputs, each given as `(name, text)`; returns the output
/// text (lines ending in `\n`) or a message naming the file and line at fault.
pub fn merge(inputs: &[(String, String)]) -> Result<String, String> {
    let mut study: Option<StudyInfo> = None;
    let mut shards: Vec<Shard> = Vec::new();
    let mut runs: Vec<(usize, &str, Row)> = Vec::new();
    for (name, text) in inputs {
        let mut summaries = 0;
        for (n, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let at = || format!("{name}:{}", n + 1);
            let v: Value =
                serde_json::from_str(line).map_err(|e| format!("{}: not JSON: {e}", at()))?;
            if v.get("summary") == Some(&Value::Bool(true)) {
                summaries += 1;
                let s: StudyInfo = serde_json::from_value(v["study"].clone())
                    .map_err(|e| format!("{}: summary without a study: {e}", at()))?;
                match &study {
                    None => study = Some(s),
                    Some(first) if first.engine != s.engine => {
                        return Err(format!(
                            "{}: a shard run by another build (engine {} where the first has {}): \
                             its results' bits differ; rerun every shard with one build",
                            at(),
                            shown(&s.engine),
                            shown(&first.engine)
                        ));
                    }
                    Some(first) if *first != s => {
                        return Err(format!("{}: a shard of a different study", at()));
                    }
                    Some(_) => {}
                }
                if let Some(sh) = v.get("shard").filter(|s| !s.is_null()) {
                    let sh: Shard = serde_json::from_value(sh.clone())
                        .map_err(|e| format!("{}: bad shard: {e}", at()))?;
                    shards.push(sh);
                }
            } else {
                let row = Row::from_line(&v).map_err(|e| format!("{}: {e}", at()))?;
                runs.push((row.index, line, row));
            }
        }
        if summaries != 1 {
            return Err(format!(
                "{name}: expected one summary line, found {summaries} (an unfinished shard?)"
            ));
        }
    }
    let study = study.ok_or("no input files")?;
    if let Some(first) = shards.first() {
        let mut seen = vec![false; first.count];
        for s in &shards {
            if s.count != first.count {
                return Err(format!(
                    "shards of {} and of {} slices mixed",
                    first.count, s.count
                ));
            }
            if std::mem::replace(&mut seen[s.index], true) {
                return Err(format!("shard {}/{} given twice", s.index, s.count));
            }
        }
        if let Some(i) = seen.iter().position(|s| !s) {
            return Err(format!("shard {i}/{} is missing", first.count));
        }
    }
    runs.sort_by_key(|r| r.0);
    for (k, r) in runs.iter().enumerate() {
        if r.0 != k {
            return Err(if r.0 < k {
                format!("run {} appears twice", r.0)
            } else {
                format!("run {k} is missing")
            });
        }
    }
    if runs.len() != study.runs {
        return Err(format!(
            "{} runs found, the study has {}",
            runs.len(),
            study.runs
        ));
    }
    let rows: Vec<Row> = runs.iter().map(|r| r.2.clone()).collect();
    let summary = summarize(&study, None, &rows);
    let mut out = String::new();
    for r in &runs {
        out.push_str(r.1);
        out.push('\n');
    }
    out.push_str(&serde_json::to_string(&summary).map_err(|e| e.to_string())?);
    out.push('\n');
    Ok(out)
}

/// An engine fingerprint as the refusal names it.
fn shown(engine: &str) -> &str {
    if engine.is_empty() {
        "unrecorded (an older build)"
    } else {
        engine
    }
}

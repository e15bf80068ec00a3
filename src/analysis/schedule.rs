//! The scheduled law's Kbd table: the linear Kbd limit of the Lew & Moon law at every node of
//! the workspace grid ([`KbdSchedule`]), times (1 − margin), and the loop configuration that
//! carries it. Built off the loop (at start and on settings changes) and cached per plant and
//! controller setting, since sweeps build many loops of the same settings.

use std::sync::Mutex;

use super::limit;
use super::linear::LinearLoop;
use crate::closed_loop::LoopConfig;
use crate::control::schedule::{SCHEDULE_N1, SCHEDULE_N2};
use crate::control::{Gains, KbdSchedule, Law};
use crate::limits::KBD;
use crate::settings::Settings;

/// The settings the limit table depends on: the law's own fields and the Kbd cap do not
/// change the Lew & Moon loop's limit.
fn limit_key(settings: &Settings) -> Settings {
    let d = Settings::default();
    let mut s = *settings;
    s.controller.law = Law::LewMoon;
    s.controller.lqg = d.controller.lqg;
    s.controller.schedule_margin = d.controller.schedule_margin;
    s.gains = Gains {
        kbd: d.gains.kbd,
        damping: true,
        ..s.gains
    };
    s
}

/// The last few limit tables, newest last.
static CACHE: Mutex<Vec<(Settings, KbdSchedule)>> = Mutex::new(Vec::new());
const CACHE_LEN: usize = 4;

/// The linear Kbd limit of the Lew & Moon loop of `settings` at every node [1/s]
/// ([`KBD`]'s maximum where it is stable over the whole range). Each node starts from its
/// neighbour's limit (the limit varies smoothly), so most nodes cost a few eigenvalue solves.
pub fn limit_table(settings: &Settings) -> KbdSchedule {
    let key = limit_key(settings);
    if let Some((_, t)) = CACHE
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .find(|(k, _)| *k == key)
    {
        return *t;
    }
    let mut table = KbdSchedule {
        kbd: [[KBD.max; SCHEDULE_N2]; SCHEDULE_N1],
    };
    for i in 0..SCHEDULE_N1 {
        let mut prev: Option<f64> = None;
        for j in 0..SCHEDULE_N2 {
            let lin = LinearLoop::at(&key, KbdSchedule::node(i, j));
            let guess = prev.or(if i > 0 {
                Some(table.kbd[i - 1][j])
            } else {
                None
            });
            let found = match guess {
                Some(g) if g < KBD.max => near(&lin, g),
                _ => limit::kbd_limit(&lin, KBD.max),
            };
            table.kbd[i][j] = found.unwrap_or(KBD.max);
            prev = found;
        }
    }
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if cache.len() >= CACHE_LEN {
        cache.remove(0);
    }
    cache.push((key, table));
    table
}

/// The limit of `lin` searched from a guess `g` [1/s]: up or down by 15 % steps to a bracket,
/// then bisection to [`limit::KBD_TOLERANCE`], both against a located [`limit::Edge`] (the
/// same answer, a few eigenvalue solves).
fn near(lin: &LinearLoop, g: f64) -> Option<f64> {
    let mut edge = limit::Edge::new(lin);
    if edge.unstable(0.0) {
        return Some(0.0);
    }
    edge.locate(g, KBD.max);
    let (mut lo, mut hi);
    if edge.unstable(g) {
        hi = g;
        lo = g / 1.15;
        while edge.unstable(lo) {
            hi = lo;
            lo /= 1.15;
            if lo < 1.0 {
                lo = 0.0;
                break;
            }
        }
    } else {
        lo = g;
        hi = (g * 1.15).min(KBD.max);
        while !edge.unstable(hi) {
            if hi >= KBD.max {
                return None;
            }
            lo = hi;
            hi = (hi * 1.15).min(KBD.max);
        }
    }
    Some(limit::bisect_edge(&mut edge, lo, hi))
}

/// The scheduled law's table for `settings`: (1 − margin) × the limit at each node.
pub fn schedule(settings: &Settings) -> KbdSchedule {
    let mut t = limit_table(settings);
    let f = 1.0 - settings.controller.schedule_margin;
    for v in t.kbd.iter_mut().flatten() {
        *v *= f;
    }
    t
}

/// `settings`' loop configuration with the design the law needs from the analysis: the
/// scheduled law's table (the LQG laws' designs: `closed_loop::complete_designs`, or the loop's construction). Allocates and
/// takes a lock: call it off the loop thread.
pub fn loop_config(settings: &Settings) -> LoopConfig {
    let mut c = settings.loop_config();
    if settings.controller.law == Law::Scheduled {
        c.schedule = Some(schedule(settings));
    }
    c
}

/// The Kbd the loop of `settings` uses when holding `q` [rad]: the setting, or for the
/// scheduled law the setting capped by the table there.
pub fn kbd_at(settings: &Settings, q: [f64; 2]) -> f64 {
    let kbd = settings.gains.kbd;
    match loop_config(settings).schedule {
        Some(t) => kbd.min(t.at(q)),
        None => kbd,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::limit::tests::bisect;
    use crate::analysis::modes;

    /// `near` with an eigenvalue solve for every question.
    fn reference_near(lin: &LinearLoop, g: f64) -> Option<f64> {
        let unstable = |k: f64| modes::spectral_radius(&lin.matrix(k)) >= 1.0;
        if unstable(0.0) {
            return Some(0.0);
        }
        let (mut lo, mut hi);
        if unstable(g) {
            hi = g;
            lo = g / 1.15;
            while unstable(lo) {
                hi = lo;
                lo /= 1.15;
                if lo < 1.0 {
                    lo = 0.0;
                    break;
                }
            }
        } else {
            lo = g;
            hi = (g * 1.15).min(KBD.max);
            while !unstable(hi) {
                if hi >= KBD.max {
                    return None;
                }
                lo = hi;
                hi = (hi * 1.15).min(KBD.max);
            }
        }
        Some(bisect(&unstable, lo, hi))
    }

    #[test]
    fn the_located_search_gives_the_plain_answer() {
        let s = limit_key(&Settings::default());
        for (i, j) in [(0, 0), (2, 3), (SCHEDULE_N1 - 1, SCHEDULE_N2 - 1)] {
            let lin = LinearLoop::at(&s, KbdSchedule::node(i, j));
            for g in [20.0, 90.0, 140.0, 700.0] {
                assert_eq!(
                    near(&lin, g),
                    reference_near(&lin, g),
                    "node ({i}, {j}) from {g}"
                );
            }
        }
    }
}

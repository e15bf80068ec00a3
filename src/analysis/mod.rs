//! Live stability analysis of the sampled closed loop (pure): the linearisation of the real
//! tick about a hold posture ([`linear`]), its modes ([`modes`]), the Kbd stability limit at the
//! posture and along each trajectory, the root locus of Kbd ([`limit`]), and the mode an
//! input shaper is designed for ([`shaping`]).

pub mod limit;
pub mod linear;
pub mod modes;
pub mod schedule;
pub mod shaping;

use serde::Serialize;

pub use limit::{KBD_TOLERANCE, LocusPoint, kbd_limit, root_locus};
pub use linear::{ASSUMPTIONS, LinearLoop};
pub use modes::{Mode, ModeKind};
pub use shaping::shaper_mode;

/// The posture check (declared in `limits`, with its range), for callers that know it here.
pub use crate::limits::check_posture;

use crate::control::TrajectoryKind;
use crate::limits::KBD;
use crate::settings::Settings;

/// The default posture: the end of the paper's cubic, (1, 1) rad.
pub const DEFAULT_POSTURE: [f64; 2] = [1.0, 1.0];

/// The report `analyze` prints and `/api/analysis` serves: the analysis and the settings it
/// was made for.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[schema(as = Analysis)]
pub struct Report {
    /// The analysis.
    #[serde(flatten)]
    pub analysis: Analysis,
    /// The full settings echo.
    pub settings: Settings,
}

/// A root-locus request: `n` Kbd values from `from` to `to` [1/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocusGrid {
    /// First Kbd [1/s].
    pub from: f64,
    /// Last Kbd [1/s].
    pub to: f64,
    /// Number of values (≥ 1).
    pub n: usize,
}

/// Largest root-locus grid accepted.
pub const MAX_LOCUS_POINTS: usize = 400;

/// Points of an automatic root locus ([`Locus::Auto`]).
pub const AUTO_LOCUS_POINTS: usize = 61;

/// Which root locus of Kbd to compute.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Locus {
    /// The given grid.
    Grid(LocusGrid),
    /// [`AUTO_LOCUS_POINTS`] values from 0 to 1.3 × the larger of the limit and Kbd (at least
    /// 100 1/s, at most the Kbd range): the region a tuner looks at.
    Auto,
}

/// What to analyse beyond the settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// Hold posture q [rad] (default: [`DEFAULT_POSTURE`]).
    pub posture: [f64; 2],
    /// Root locus of Kbd, if wanted.
    pub locus: Option<Locus>,
    /// Also compute the minimum limit along each trajectory (default: yes).
    pub along_paths: bool,
}

impl Default for Request {
    fn default() -> Self {
        Self {
            posture: DEFAULT_POSTURE,
            locus: None,
            along_paths: true,
        }
    }
}

/// The Kbd limit's minimum over the postures each trajectory passes through [1/s] (`None`:
/// stable over the whole Kbd range everywhere on it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct AlongPaths {
    /// Along the cubic (0,0) ↔ (1,1) (both directions pass the same postures).
    pub cubic: Option<f64>,
    /// Along the circle.
    pub circle: Option<f64>,
    /// Posture [rad] where the cubic's minimum occurs.
    pub cubic_posture: Option<[f64; 2]>,
    /// Posture [rad] where the circle's minimum occurs.
    pub circle_posture: Option<[f64; 2]>,
}

/// The Kbd limit at the posture the next motion of a kind ends in (and holds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct MotionEnd {
    /// The posture the motion ends in [rad].
    pub posture: [f64; 2],
    /// The Kbd limit there [1/s] (`None`: stable over the Kbd range).
    pub kbd_limit: Option<f64>,
    /// The Kbd the law applies there [1/s] ([`Analysis::kbd_in_use`]).
    pub kbd_in_use: Option<f64>,
}

/// The next motion of each kind from the analysed posture: where it ends and the limit there.
/// A Kbd past it means the run ends in a sustained or growing oscillation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct MotionEnds {
    /// The next cubic (from (1, 1) it goes back to (0, 0)).
    pub cubic: MotionEnd,
    /// The circle.
    pub circle: MotionEnd,
}

/// The analysis of one setting at one posture.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[schema(as = AnalysisAtPosture)]
pub struct Analysis {
    /// Hold posture q [rad].
    pub posture: [f64; 2],
    /// max |z| over all modes (+∞ reported as null when the eigenvalues failed).
    #[schema(value_type = Option<f64>, required = true)]
    pub spectral_radius: f64,
    /// True when every mode lies inside the unit circle.
    pub stable: bool,
    /// The mode that dominates the base.
    pub base_mode: Option<Mode>,
    /// Smallest Kbd ≥ 0 [1/s] at which the loop is unstable at this posture, everything else
    /// as set (to [`KBD_TOLERANCE`]); `None` if stable up to the Kbd range's maximum.
    #[schema(required = true)]
    pub kbd_limit: Option<f64>,
    /// The Kbd the law applies at this posture [1/s]: the setting (`lew_moon`), the setting
    /// capped by the table (`scheduled`), 0 with damping off; `None` for the laws that do not
    /// use Kbd (`lqg`, `lqr_ideal`).
    pub kbd_in_use: Option<f64>,
    /// How far Kbd can rise before the limit, as a factor (limit / the Kbd in use); `None`
    /// when that Kbd is 0 or not used, damping is off or there is no limit.
    pub kbd_margin: Option<f64>,
    /// The limit's minimum along each trajectory (`None` if not asked for). A motion passes
    /// these postures briefly; where it ends counts ([`Analysis::motion_ends`]).
    pub kbd_limit_along: Option<AlongPaths>,
    /// The limit at the end posture of the next motion of each kind (`None` if the paths were
    /// not asked for).
    pub motion_ends: Option<MotionEnds>,
    /// Every mode, slowest-decaying first (one per complex pair).
    pub modes: Vec<Mode>,
    /// The root locus of Kbd, if asked for.
    pub locus: Option<Vec<LocusPoint>>,
    /// What the linear model leaves out.
    pub assumptions: &'static str,
}

/// The Kbd the loop of `settings` applies when holding `q` [rad] (see [`Analysis::kbd_in_use`]).
pub fn kbd_in_use(settings: &Settings, q: [f64; 2]) -> Option<f64> {
    match settings.controller.law {
        crate::control::Law::Lqg | crate::control::Law::LqrIdeal => None,
        _ if !settings.gains.damping => Some(0.0),
        _ => Some(schedule::kbd_at(settings, q)),
    }
}

/// Analyses `settings` (validated) as `request` asks.
pub fn analyze(settings: &Settings, request: &Request) -> Analysis {
    // Every posture visited is linearised once and its full limit searched once.
    let mut postures = limit::Postures::new(settings);
    let gains = settings.gains();
    // The scheduled law runs Kbd capped by its table at the posture.
    let kbd_now = if gains.damping {
        schedule::kbd_at(settings, request.posture)
    } else {
        0.0
    };
    let kbd_limit = postures.limit(request.posture, KBD.max);
    let lin = postures.lin(request.posture).clone();
    let a = lin.matrix(kbd_now);
    let modes = modes::modes(&a, &lin.vars).unwrap_or_default();
    let spectral_radius = if modes.is_empty() {
        f64::INFINITY
    } else {
        modes.iter().map(|m| m.magnitude).fold(0.0, f64::max)
    };
    let kbd_now_used = kbd_in_use(settings, request.posture);
    let kbd_margin = match (kbd_limit, kbd_now_used) {
        (Some(l), Some(k)) if gains.damping && k > 0.0 => Some(l / k),
        _ => None,
    };
    // The link lengths of the loop analysed (the trajectories' inverse kinematics use them).
    let plant = settings.loop_config().plant;
    let links = [plant.l1, plant.l2];
    let kbd_limit_along = request.along_paths.then(|| {
        let mut path = |kind| limit::kbd_limit_along(&mut postures, kind, links, KBD.max);
        let cubic = path(TrajectoryKind::Cubic);
        let circle = path(TrajectoryKind::Circle);
        AlongPaths {
            cubic: cubic.map(|c| c.0),
            circle: circle.map(|c| c.0),
            cubic_posture: cubic.map(|c| c.1),
            circle_posture: circle.map(|c| c.1),
        }
    });
    let motion_ends = request.along_paths.then(|| {
        let mut end = |kind| {
            let traj = crate::closed_loop::next_trajectory(kind, request.posture, links);
            let posture = traj.eval(traj.duration()).q;
            let same = (posture[0] - request.posture[0]).abs() < 1e-9
                && (posture[1] - request.posture[1]).abs() < 1e-9;
            let kbd_limit = if same {
                kbd_limit
            } else {
                postures.limit(posture, KBD.max)
            };
            MotionEnd {
                posture,
                kbd_limit,
                kbd_in_use: kbd_in_use(settings, posture),
            }
        };
        MotionEnds {
            cubic: end(TrajectoryKind::Cubic),
            circle: end(TrajectoryKind::Circle),
        }
    });
    let locus = request.locus.map(|l| {
        let g = match l {
            Locus::Grid(g) => g,
            Locus::Auto => LocusGrid {
                from: 0.0,
                to: (1.3 * kbd_limit.unwrap_or(KBD.max).max(gains.kbd)).clamp(100.0, KBD.max),
                n: AUTO_LOCUS_POINTS,
            },
        };
        limit::root_locus(&lin, g.from, g.to, g.n.clamp(1, MAX_LOCUS_POINTS))
    });
    Analysis {
        posture: request.posture,
        spectral_radius,
        stable: spectral_radius < 1.0,
        base_mode: modes::base_mode(&modes),
        kbd_limit,
        kbd_in_use: kbd_now_used,
        kbd_margin,
        kbd_limit_along,
        motion_ends,
        modes,
        locus,
        assumptions: linear::ASSUMPTIONS,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Law;

    fn at_11(s: &Settings) -> Analysis {
        analyze(
            s,
            &Request {
                posture: [1.0, 1.0],
                locus: None,
                along_paths: false,
            },
        )
    }

    #[test]
    fn the_margin_is_to_the_kbd_the_law_uses() {
        let lm = Settings::default();
        let a = at_11(&lm);
        assert_eq!(a.kbd_in_use, Some(lm.gains.kbd));
        let limit = a.kbd_limit.unwrap();
        approx::assert_relative_eq!(a.kbd_margin.unwrap(), limit / lm.gains.kbd);
        // Scheduled with a high cap: the table's Kbd, (1 − margin) × the limit here.
        let mut sch = lm;
        sch.controller.law = Law::Scheduled;
        sch.gains.kbd = 1000.0;
        let a = at_11(&sch);
        let used = a.kbd_in_use.unwrap();
        assert!(used < 1000.0, "{used}");
        approx::assert_relative_eq!(a.kbd_margin.unwrap(), 1.0 / 0.8, max_relative = 0.02);
        // The LQG laws do not use Kbd: no Kbd in use, no margin.
        for law in [Law::Lqg, Law::LqrIdeal] {
            let mut s = lm;
            s.controller.law = law;
            let a = at_11(&s);
            assert_eq!((a.kbd_in_use, a.kbd_margin), (None, None), "{law:?}");
            assert!(a.stable);
        }
    }
}

//! The engine fingerprint a study's summary carries: a hash of the bits of short canonical runs
//! (every control law, the cubic and the circle), so that `merge` refuses shards whose
//! arithmetic differs — nodes running different builds — instead of mixing their results.

use std::sync::OnceLock;

use crate::control::{Law, TrajectoryKind};
use crate::experiment::Experiment;

/// Sixteen hex digits: FNV-1a over the state and torque bits of every sample of eight 0.5 s
/// runs. Equal on every CPU for one build (the results are); it changes whenever a change to
/// the plant, a law, the sensors or `fmath` moves any of those bits. Computed once per process
/// (≈ 80 ms in a release build on the 2-core VM, beside a CI run).
pub fn fingerprint() -> &'static str {
    static F: OnceLock<String> = OnceLock::new();
    F.get_or_init(|| {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: f64| {
            for b in x.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        for law in [Law::LewMoon, Law::Lqg, Law::LqrIdeal, Law::Scheduled] {
            for trajectory in [TrajectoryKind::Cubic, TrajectoryKind::Circle] {
                let mut e = Experiment {
                    trajectory,
                    duration: 0.5,
                    ..Experiment::default()
                };
                e.settings.controller.law = law;
                e.run(|s| {
                    for x in [s.y, s.y_dot, s.q[0], s.q[1], s.q_dot[0], s.q_dot[1]] {
                        eat(x);
                    }
                    for x in s.tau {
                        eat(x);
                    }
                });
            }
        }
        format!("{h:016x}")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingerprint_is_sixteen_hex_digits_and_stable() {
        let f = fingerprint();
        assert_eq!(f.len(), 16);
        assert!(f.chars().all(|c| c.is_ascii_hexdigit()));
        assert_eq!(fingerprint(), f);
    }
}

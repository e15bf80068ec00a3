//! The LQG laws' design model, between `control` and the closed loop: the nominal plant
//! without Coulomb friction, one sample of it linearised at a hold posture, and the designs
//! (`control::lqg`) for the postures a loop can hold, built ahead of time. Allocation-free but
//! two Riccati solves per posture: never on the live loop thread (the hand-off builds them).
//! It must not import the closed loop (the loop imports it; the sample period is passed in).

use crate::control::lqg::{LqgDesign, LqgTable, LqgWeights, Mat, NU, NX};
use crate::control::{BASE_QUANTUM, JOINT_QUANTUM};
use crate::sim::{Plant, PlantParams, PlantState};

/// The LQG laws' design model: the nominal plant (spec §2) without the Coulomb friction
/// (not smooth at rest); the viscous friction stays. Like `nominal_model`, never a what-if.
pub fn design_params() -> PlantParams {
    PlantParams {
        coulomb_friction: [0.0; 2],
        ..PlantParams::default()
    }
}

/// One sample `dt` [s] of `plant` linearised at rest at `q` [rad] with τ = 0 (ZOH, central
/// differences of the real RK4 step): x_{k+1} ≈ A x_k + B τ_k in the order (y, q1, q2, ẏ, q̇1,
/// q̇2). Fixed size, no allocation.
pub fn plant_jacobian(plant: &Plant, q: [f64; 2], dt: f64) -> (Mat<NX, NX>, Mat<NX, NU>) {
    let rest = PlantState::at_rest(q);
    let flat = |s: &PlantState| [s.x[0], s.x[1], s.x[2], s.v[0], s.v[1], s.v[2]];
    let mut a = Mat::<NX, NX>::zeros();
    for i in 0..NX {
        let h = 1e-6;
        let mut plus = rest;
        let mut minus = rest;
        if i < 3 {
            plus.x[i] += h;
            minus.x[i] -= h;
        } else {
            plus.v[i - 3] += h;
            minus.v[i - 3] -= h;
        }
        let (p, m) = (
            flat(&plant.step(&plus, [0.0; 2], dt)),
            flat(&plant.step(&minus, [0.0; 2], dt)),
        );
        for r in 0..NX {
            a[(r, i)] = (p[r] - m[r]) / (2.0 * h);
        }
    }
    let mut b = Mat::<NX, NU>::zeros();
    for j in 0..NU {
        let h = 1e-4;
        let mut tp = [0.0; 2];
        let mut tm = [0.0; 2];
        tp[j] = h;
        tm[j] = -h;
        let (p, m) = (
            flat(&plant.step(&rest, tp, dt)),
            flat(&plant.step(&rest, tm, dt)),
        );
        for r in 0..NX {
            b[(r, j)] = (p[r] - m[r]) / (2.0 * h);
        }
    }
    (a, b)
}

/// The LQG design (LQR and Kalman filter on the quantised encoders) of the design model
/// linearised at `hold` [rad], weights `w`, sample period `dt` [s]; `None` if a Riccati
/// equation has no stabilising solution.
pub fn design(w: &LqgWeights, hold: [f64; 2], dt: f64) -> Option<LqgDesign> {
    let plant = Plant::new(design_params());
    let (a, b) = plant_jacobian(&plant, hold, dt);
    LqgDesign::new(
        a,
        b,
        hold,
        w,
        (BASE_QUANTUM, JOINT_QUANTUM),
        dt,
        plant.params().m_yy(),
    )
}

/// Adds to `table` a design for each of `holds` [rad] it lacks; returns how many it designed.
pub fn complete(table: &mut LqgTable, w: &LqgWeights, holds: &[[f64; 2]], dt: f64) -> usize {
    let mut designed = 0;
    for &q in holds {
        if !table.contains(q) {
            let ok = table.insert(q, design(w, q, dt));
            debug_assert!(
                ok,
                "an LqgTable holds {} postures",
                crate::control::lqg::LQG_POSTURES
            );
            designed += 1;
        }
    }
    designed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complete_designs_only_what_is_missing() {
        let w = LqgWeights::default();
        let mut t = LqgTable::default();
        let holds = [[0.0, 0.0], [1.0, 1.0]];
        assert_eq!(complete(&mut t, &w, &holds, 0.002), 2);
        assert_eq!(t.get([1.0, 1.0]), design(&w, [1.0, 1.0], 0.002));
        assert!(t.get([0.0, 0.0]).is_some());
        assert_eq!(
            complete(&mut t, &w, &holds, 0.002),
            0,
            "nothing left to design"
        );
        assert_eq!(complete(&mut t, &w, &[[0.5, 0.5]], 0.002), 1);
        assert_eq!(t.len(), 3);
    }
}

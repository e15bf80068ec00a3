"""MuJoCo reference: the same plant (spring-mounted base + two-link arm, top view, the
parameters of src/sim/params.rs' defaults) rolled out in MuJoCo's C `rollout` at the same
integration step as ours (RK4, 2 ms / 10 substeps = 0.2 ms), torques held at zero: the plant
alone, no controller. Prints simulated seconds per wall second on one thread.

    pip install mujoco && python3 benches/mujoco_plant.py [SIM_SECONDS]

Compare with `cargo bench --no-default-features --bench closed_loop` run right after it
(the README's speed table does both in one sitting)."""

import sys
import time

import mujoco
import numpy as np
from mujoco import rollout

# src/sim/params.rs defaults
L1, LC1, M1, I1 = 0.285, 0.11375, 0.60, 0.0025637
LC2, M2, I2 = 0.1425, 0.156, 0.0010559
GEAR, ROTOR = 19.7, 2.0e-6
MB, KB, CB = 4.0, 38.67, 1.35
VISC = (0.010, 0.005)
COULOMB = (0.060, 0.040)

XML = f"""
<mujoco model="compliant-base-arm">
  <option timestep="0.0002" integrator="RK4" gravity="0 0 0"/>
  <worldbody>
    <body name="base">
      <joint name="y_b" type="slide" axis="0 1 0" stiffness="{KB}" damping="{CB}"/>
      <inertial pos="0 0 0" mass="{MB}" diaginertia="1e-3 1e-3 1e-3"/>
      <body name="link1">
        <joint name="q1" type="hinge" axis="0 0 1" armature="{ROTOR * GEAR**2}"
               damping="{VISC[0]}" frictionloss="{COULOMB[0]}"/>
        <inertial pos="{LC1} 0 0" mass="{M1}" diaginertia="{I1 / 2} {I1 / 2} {I1}"/>
        <body name="link2" pos="{L1} 0 0">
          <joint name="q2" type="hinge" axis="0 0 1" armature="{ROTOR * GEAR**2}"
                 damping="{VISC[1]}" frictionloss="{COULOMB[1]}"/>
          <inertial pos="{LC2} 0 0" mass="{M2}" diaginertia="{I2 / 2} {I2 / 2} {I2}"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="q1"/>
    <motor joint="q2"/>
  </actuator>
</mujoco>
"""


def main():
    sim_seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 30.0
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    data.qpos[:] = [0.01, 0.0, 0.0]  # a base displacement, so the spring rings
    mujoco.mj_forward(model, data)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.empty(nstate)
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    nstep = int(round(sim_seconds / model.opt.timestep))
    control = np.zeros((1, nstep, model.nu))
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        rollout.rollout(model, data, state[None, :], control, nstep=nstep)
        best = min(best, time.perf_counter() - t0)
    print(f"mujoco {mujoco.__version__}: {sim_seconds:.0f} s of the plant alone (RK4, 0.2 ms) "
          f"in {best * 1e3:.1f} ms fastest of 5 = {sim_seconds / best:.0f} simulated s per wall s, one thread")


if __name__ == "__main__":
    main()

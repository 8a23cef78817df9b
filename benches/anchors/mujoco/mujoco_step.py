"""MuJoCo per-step time, as the same-run anchor of benches/plant.rs.

Usage: python3 mujoco_step.py CONFIG.toml
Builds the paper plant's MuJoCo model with the MuJoCo driver's own model builder
(drivers/mujoco/mujoco_plant.py: the URDF through MuJoCo's importer, locked joints removed, rotor
inertia as armature, one current-controlled motor per joint, RK4 at plant.step_s), once with
contact "none" (free chain) and once "rigid" (a MuJoCo connect equality holding the tool on the
plane), both reset to the spec §4 start. Prints "ready <mujoco version> <nv>", then answers each
stdin line "<variant> <steps>" with the mean time per step (µs) of one mujoco.rollout of that
many steps (the stepping loop runs in C; the one Python call per batch is amortised over the
batch). Variants: rk4_free, rk4_rigid, euler_free. "quit" ends.

The control is the start's equilibrium currents plus a slow sinusoid (as the Rust bench's
voltages), precomputed per batch size, so every step sees a new state. MuJoCo's motors take the
armature current as control: the current ODE of the DC motors (eqs. 4-6), which hfpc's RK4
integrates with the arm, is not part of these steps.
"""
import os
import sys
import time

import numpy as np
import mujoco
import mujoco.rollout

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
sys.path.insert(0, os.path.join(ROOT, "drivers", "mujoco"))
import mujoco_plant as mp  # noqa: E402


def build(config, contact, integrator):
    tree = mp.load_config_tree(config)
    plant = mp.MujocoPlant(mp.PlantParams.from_tree(tree, contact_override=contact))
    plant.reset_to_start()
    m, d = plant.model, plant.data
    m.opt.integrator = integrator
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    return m, d, state, np.array(plant.current_a)


def main():
    config = sys.argv[1]
    variants = {
        "rk4_free": build(config, "none", mujoco.mjtIntegrator.mjINT_RK4),
        "rk4_rigid": build(config, "rigid", mujoco.mjtIntegrator.mjINT_RK4),
        "euler_free": build(config, "none", mujoco.mjtIntegrator.mjINT_EULER),
    }
    nv = variants["rk4_free"][0].nv
    print(f"ready {mujoco.__version__} {nv}", flush=True)
    buffers = {}
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        if words[0] == "quit":
            break
        name, steps = words[0], int(words[1])
        if name not in variants:
            print(f"error unknown variant {name}", flush=True)
            continue
        m, d, x0, i0 = variants[name]
        key = (name, steps)
        if key not in buffers:
            t = np.arange(steps) * m.opt.timestep * 2 * np.pi
            wiggle = np.stack([0.02 * np.sin(t), 0.05 * np.sin(1.3 * t), 0.03 * np.cos(0.7 * t)], 1)
            ctrl = i0[None, :] + wiggle[:, : m.nu]
            out = np.empty((1, steps, x0.size))
            buffers[key] = (ctrl[None, :, :].copy(), out)
        ctrl, out = buffers[key]
        t0 = time.perf_counter()
        mujoco.rollout.rollout(m, d, x0, ctrl, nstep=steps, state=out, skip_checks=False)
        us = (time.perf_counter() - t0) / steps * 1e6
        if not np.all(np.isfinite(out[0, -1])):
            print("error state not finite", flush=True)
            continue
        print(f"{us:.6f}", flush=True)


if __name__ == "__main__":
    main()

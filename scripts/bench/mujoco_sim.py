#!/usr/bin/env python3
"""MuJoCo baseline for `mpcrl bench sim`: steps the same MJCF the same way.

Same model file, dt 0.005 s, 4 physics steps per control step (--physics-dt-secs and
--decimation change both sides, e.g. 0.01 and 2 for the biped tasks' 100 Hz), targets
q0 + 0.2 sin(2*pi*1.5*t + 0.7*env + joint) set at every control step (position actuators with
the file's kp/kv/forcerange), 5 warm-up control steps. MuJoCo options per spec 3.3:
implicitfast, Newton, 10 iterations, 20 line-search iterations.

Prints CPU us per env step (control rate) for a Python loop over MjData and, when available,
for mujoco.rollout (C loop). With --mpcrl BIN it also runs `BIN bench sim` on the same file with
one thread, interleaved with MuJoCo for --rounds rounds, and prints the CPU-time ratio
mpcrl / MuJoCo rollout per round and its median. Usage:
  python3 scripts/bench/mujoco_sim.py --robot sim/models/biped12.xml --envs 1,64 --env-steps 6400 \
      --mpcrl target/release/mpcrl --rounds 3 [--joints multibody,impulse]
(--joints times each mpcrl joint representation in every round.)
"""
import statistics
import subprocess
import argparse
import math
import time

import numpy as np
import mujoco


def targets(q0, k, dt, env, amp=0.2, freq=1.5):
    t = k * dt
    j = np.arange(len(q0))
    return q0 + amp * np.sin(2 * math.pi * freq * t + 0.7 * env + j)


def setup(path, dt=0.005):
    m = mujoco.MjModel.from_xml_path(path)
    m.opt.timestep = dt
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    m.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    m.opt.iterations = 10
    m.opt.ls_iterations = 20
    return m


def home(m, d):
    if m.nkey > 0:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    else:
        mujoco.mj_resetData(m, d)
    mujoco.mj_forward(m, d)


def q0_of(m):
    d = mujoco.MjData(m)
    home(m, d)
    return np.array([d.qpos[m.jnt_qposadr[m.actuator_trnid[a, 0]]] for a in range(m.nu)])


def python_loop(m, n, steps, decimation=4):
    q0 = q0_of(m)
    datas = []
    for _ in range(n):
        d = mujoco.MjData(m)
        home(m, d)
        datas.append(d)
    dt = m.opt.timestep * decimation
    for k in range(5):
        for e, d in enumerate(datas):
            d.ctrl[:] = targets(q0, k, dt, e)
            mujoco.mj_step(m, d, nstep=decimation)
    c0, w0 = time.process_time(), time.perf_counter()
    for k in range(5, 5 + steps):
        for e, d in enumerate(datas):
            d.ctrl[:] = targets(q0, k, dt, e)
            mujoco.mj_step(m, d, nstep=decimation)
    c1, w1 = time.process_time(), time.perf_counter()
    z = float(np.mean([d.qpos[2] for d in datas]))
    return (c1 - c0) / (n * steps) * 1e6, (w1 - w0) / (n * steps) * 1e6, z


def c_rollout(m, n, steps, threads, decimation=4):
    try:
        from mujoco import rollout
    except ImportError:
        return None
    q0 = q0_of(m)
    dt = m.opt.timestep * decimation
    d = mujoco.MjData(m)
    home(m, d)
    # Warm-up state after 5 control steps for each env.
    state_size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.zeros((n, state_size))
    for e in range(n):
        de = mujoco.MjData(m)
        home(m, de)
        for k in range(5):
            de.ctrl[:] = targets(q0, k, dt, e)
            mujoco.mj_step(m, de, nstep=decimation)
        mujoco.mj_getState(m, de, init[e], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.zeros((n, steps * decimation, m.nu))
    for e in range(n):
        for k in range(steps):
            ctrl[e, k * decimation:(k + 1) * decimation, :] = targets(q0, 5 + k, dt, e)
    datas = [mujoco.MjData(m) for _ in range(max(1, threads))]
    c0, w0 = time.process_time(), time.perf_counter()
    if threads > 1:
        rollout.rollout(m, datas, init, ctrl)
    else:
        rollout.rollout(m, datas[0], init, ctrl)
    c1, w1 = time.process_time(), time.perf_counter()
    return (c1 - c0) / (n * steps) * 1e6, (w1 - w0) / (n * steps) * 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", required=True)
    ap.add_argument("--envs", default="1,64")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--env-steps", type=int, default=6400)
    ap.add_argument("--mpcrl", help="path of the mpcrl binary to compare against")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--physics-dt-secs", type=float, default=0.005)
    ap.add_argument("--decimation", type=int, default=4)
    ap.add_argument("--joints", default="multibody",
                    help="comma-separated mpcrl joint representations (multibody, impulse), each timed per round")
    a = ap.parse_args()
    m = setup(a.robot, a.physics_dt_secs)
    dec = a.decimation
    envs = [int(x) for x in a.envs.split(",")]
    print(f"mujoco {mujoco.__version__} robot {a.robot} nu {m.nu} nv {m.nv} mass {sum(m.body_mass):.2f} kg, "
          f"dt {m.opt.timestep} s x decimation {dec}")
    joints = [j for j in a.joints.split(",") if j]
    ratios = {(n, j): [] for n in envs for j in joints}
    for rnd in range(a.rounds):
        print(f"--- round {rnd + 1}")
        print(f"{'envs':>6} {'python CPU us/step':>20} {'python wall us/step':>20} {'rollout CPU us/step':>20} {'rollout wall us/step':>21} {'joints':>10} {'mpcrl CPU us/step':>18} {'ratio':>7}")
        for n in envs:
            steps = max(20, a.env_steps // n)
            pc, pw, _ = python_loop(m, n, steps, dec)
            r = c_rollout(m, n, steps, a.threads, dec)
            rc, rw = (f"{r[0]:.1f}", f"{r[1]:.1f}") if r else ("n/a", "n/a")
            for j in joints if a.mpcrl else ["-"]:
                mc, ratio = "n/a", "n/a"
                if a.mpcrl:
                    out = subprocess.run([a.mpcrl, "bench", "sim", "--robot", a.robot, "--envs", str(n), "--threads", "1",
                                          "--env-steps", str(a.env_steps), "--joints", j,
                                          "--physics-dt-secs", str(a.physics_dt_secs),
                                          "--decimation", str(dec)],
                                         capture_output=True, text=True, check=True).stdout
                    row = [ln.split() for ln in out.splitlines() if ln.split() and ln.split()[0] == str(n)]
                    if row:
                        cpu = float(row[-1][3])
                        base = r[0] if r else pc
                        ratios[(n, j)].append(cpu / base)
                        mc, ratio = f"{cpu:.1f}", f"{cpu / base:.2f}"
                print(f"{n:>6} {pc:>20.1f} {pw:>20.1f} {rc:>20} {rw:>21} {j:>10} {mc:>18} {ratio:>7}")
    if a.mpcrl:
        for (n, j), rs in ratios.items():
            if rs:
                print(f"envs {n}, {j} joints: median mpcrl/MuJoCo CPU ratio {statistics.median(rs):.2f} "
                      f"(range {min(rs):.2f}-{max(rs):.2f}) over {len(rs)} rounds")


if __name__ == "__main__":
    main()

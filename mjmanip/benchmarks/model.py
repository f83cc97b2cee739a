"""Per-call cost of forward kinematics + Jacobian + mass matrix, side by side in one run.

Backends: MuJoCo (mj_kinematics, mj_comPos, mj_crb, mj_jacSite, mj_fullM — the minimal pipeline
for these three quantities), mjmanip's numpy closed forms (fk + geometric Jacobian; the CRS A465
also has its closed-form H), Pinocchio and Robotics Toolbox built from the same DH table
(:mod:`mjmanip.benchmarks.oracles`). Also prints the largest relative disagreement of each backend with MuJoCo over
the same configurations, so the table says what was computed as well as how fast.

    python -m mjmanip.benchmarks.model [--calls 2000] [--markdown docs/oracles.md]

Times are medians of 5 repeats of ``--calls`` calls, microseconds per call (fk + J + M together).
Ratios are against MuJoCo in the same run.
"""
from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import mujoco
import numpy as np

from mjmanip.benchmarks.oracles import (NAMES, mujoco_quantities, pinocchio_model, pinocchio_quantities, random_q,
                                        random_robot, rel, rtb_model, rtb_quantities)
from mjmanip.model import crs_a465, robots
from mjmanip.util.compat import full_inertia


def mujoco_backend(robot):
    model = robot.to_model()
    data = mujoco.MjData(model)
    sid = model.site("ee").id
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    M = np.zeros((model.nv, model.nv))

    def call(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_crb(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, sid)
        full_inertia(model, data, M)
        T = np.eye(4)
        T[:3, :3] = data.site_xmat[sid].reshape(3, 3)
        T[:3, 3] = data.site_xpos[sid]
        return T, np.vstack([jacp, jacr]), M.copy()

    return call


def numpy_backend(robot):
    has_H = robot.name.startswith("crs_a465")

    def call(q):
        return robot.fk(q), robot.jacobian(q), (crs_a465.inertia(q) if has_H else None)

    return call


def pinocchio_backend(robot):
    import pinocchio as pin

    model, fid = pinocchio_model(robot)
    data = model.createData()

    def call(q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        M = pin.crba(model, data, q)
        return data.oMf[fid].homogeneous, J, np.triu(M) + np.triu(M, 1).T

    return call


def rtb_backend(robot):
    r = rtb_model(robot)
    S = r.mjmanip_signs

    def call(q):
        qs = S * q
        return np.asarray(r.fkine(qs).A), np.asarray(r.jacob0(qs)) * S, np.asarray(r.inertia(qs)) * np.outer(S, S)

    return call


def per_call_us(fn, Q, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for q in Q:
            fn(q)
        times.append((time.perf_counter() - t0) / len(Q) * 1e6)
    return statistics.median(times)


def oracle_table(n_configs: int = 20) -> list[str]:
    """The oracle tests' comparison (tests/test_oracles.py) as a table of worst relative errors."""
    import mujoco as mj

    cases = [("puma560", robots.puma560())] + [
        (f"random-{s}", random_robot(np.random.default_rng(s))) for s in range(6)]
    rows = ["## Oracle agreement: worst relative error over 20 random (q, q̇) per robot", "",
            "| robot | joints | oracle | " + " | ".join(NAMES) + " |", "|---|---|---|" + "---|" * len(NAMES)]
    for label, robot in cases:
        model = robot.to_model()
        data = mj.MjData(model)
        pm, fid = pinocchio_model(robot)
        rt = rtb_model(robot)
        rng = np.random.default_rng(1234)
        worst = {"Pinocchio": np.zeros(5), "Robotics Toolbox": np.zeros(5)}
        for _ in range(n_configs):
            q, v = random_q(rng, robot), rng.normal(size=robot.n)
            ours = mujoco_quantities(model, data, q, v)
            for name, ref in (("Pinocchio", pinocchio_quantities(pm, fid, q, v)), ("Robotics Toolbox", rtb_quantities(rt, q, v))):
                worst[name] = np.maximum(worst[name], [rel(a, b) for a, b in zip(ours, ref)])
        for name, w in worst.items():
            rows.append(f"| {label} | {robot.kinds} | {name} | " + " | ".join(f"{e:.1e}" for e in w) + " |")
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--markdown", type=Path, help="also write the tables to this markdown file")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")

    cases = [("crs_a465 (3-DOF)", robots.crs_a465()), ("puma560 (6-DOF)", robots.puma560())]
    backends = [("MuJoCo", mujoco_backend), ("numpy closed form", numpy_backend),
                ("Pinocchio", pinocchio_backend), ("Robotics Toolbox", rtb_backend)]
    speed = ["| robot | backend | µs per call (fk + J + M) | × MuJoCo |", "|---|---|---|---|"]
    agree = ["| robot | backend | max rel. error fk | J | M |", "|---|---|---|---|---|"]
    rng = np.random.default_rng(0)
    for label, robot in cases:
        Q = np.array([random_q(rng, robot) for _ in range(args.calls)])
        fns = {name: make(robot) for name, make in backends}
        ref = [fns["MuJoCo"](q) for q in Q[:50]]
        base = None
        for name, fn in fns.items():
            t = per_call_us(fn, Q)
            base = base or t
            note = "" if name != "numpy closed form" or robot.name.startswith("crs") else " (fk + J only)"
            speed.append(f"| {label} | {name}{note} | {t:.1f} | {t / base:.2f} |")
            if name == "MuJoCo":
                continue
            errs = np.zeros(3)
            for q, r in zip(Q[:50], ref):
                out = fn(q)
                errs = np.maximum(errs, [rel(o, x) if o is not None else np.nan for o, x in zip(out, r)])
            agree.append(f"| {label} | {name} | " + " | ".join("n/a" if np.isnan(e) else f"{e:.1e}" for e in errs) + " |")
        # numpy batched: the closed forms are vectorised over configurations
        t0 = time.perf_counter()
        robot.fk(Q)
        robot.jacobian(Q)
        t = (time.perf_counter() - t0) / len(Q) * 1e6
        speed.append(f"| {label} | numpy closed form, batch of {len(Q)} (fk + J) | {t:.1f} | {t / base:.2f} |")
    text = "\n".join(["## Cost per call", "", *speed, "", "## Agreement with MuJoCo (50 random configurations)", "",
                      *agree, "", *oracle_table()])
    print(text)
    if args.markdown:  # keep any prose above the first generated heading
        old = args.markdown.read_text() if args.markdown.exists() else ""
        head = old.split("## Cost per call")[0]
        args.markdown.write_text(head + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

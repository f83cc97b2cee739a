"""Robustness of the visual servo loop (test one's goal, torque reading) to the set-up.

    python scripts/robustness.py --out DIR [--studies angle,roll2,position,noise,drops,view]
                                 [--samplings continuous,multirate] [--seconds S]
                                 [--measurement closed-form|rendered]

Studies (each writes DIR/<study>.md, a table, and DIR/<study>.png, final ‖ỹ‖ against the
parameter; everything also goes to DIR/robustness.json):

* ``angle``    — camera-one angle error θ1 − θ'1 = 0 … 45° (physical roll, the controller assumes 0).
* ``roll2``    — a physical roll θ2 of camera two (0, 30, 75°: the thesis' Table 4.3 value), which
                 mixes x into y3.
* ``position`` — each camera moved ±5 cm along x, y, z from Table 4.3 (uncalibrated: the
                 controller does not know where the cameras are anyway).
* ``noise``    — Gaussian pixel noise, σ = 0 … 5 px, on each seen coordinate (the frame channel).
* ``drops``    — each frame lost with probability p = 0 … 0.5.
* ``view``     — the marker leaves one camera's view: camera two occluded for 1 s (t = 1…2 s,
                 with a 2 s loss tolerance) and a goal outside camera two's image (y3 = 1100 px).
                 The loop must hold or stop safely and say so.

The closed-form projection by default; ``--measurement rendered`` uses the segmented frames.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import mjmanip  # noqa: F401
from mjmanip.servo.experiments import ServoConfig, run_servo
from mjmanip.util.jsonio import write_json
from mjmanip.vision.sensors import MEASUREMENTS

STUDIES = ("angle", "roll2", "position", "noise", "drops", "view")


def _cases(study: str) -> list[tuple[str, float, dict]]:
    """(label, x value for the plot, ServoConfig changes)."""
    if study == "angle":
        return [(f"{a:g}°", a, dict(theta1=math.radians(a))) for a in (0, 7.5, 15, 22.5, 30, 37.5, 45)]
    if study == "roll2":
        return [(f"θ2 = {a:g}°", a, dict(theta2=math.radians(a))) for a in (0, 30, 75)]
    if study == "position":
        out = [("nominal", 0.0, {})]
        for cam, key in ((1, "oc1_offset"), (2, "oc2_offset")):
            for axis, name in enumerate("xyz"):
                for s in (-0.05, 0.05):
                    off = [0.0, 0.0, 0.0]
                    off[axis] = s
                    out.append((f"camera {cam} {name} {s * 100:+.0f} cm", len(out), {key: tuple(off)}))
        return out
    if study == "noise":
        return [(f"σ = {s:g} px", s, dict(pixel_noise_px=s)) for s in (0, 0.5, 1, 2, 5)]
    if study == "drops":
        return [(f"p = {p:g}", p, dict(drop_prob=p)) for p in (0, 0.1, 0.3, 0.5)]
    if study == "view":
        return [("camera two occluded 1–2 s", 0, dict(blackout=(1, 1.0, 2.0), max_lost_s=2.0)),
                ("goal outside camera two (y3 = 1100 px)", 1, dict(y_goal=(1850.0, 100.0, 1100.0)))]
    raise ValueError(f"unknown study {study!r}; known {STUDIES}")


def _row(label: str, sampling: str, s: dict) -> dict:
    return dict(case=label, sampling=sampling, final_error_px=s["final_error_px"],
                settling_time_norm_s=s["settling_time_norm_s"], max_overshoot_px=max(s["overshoot_px"]),
                peak_voltage_v=max(s["peak_voltage_v"]), diverged=s["diverged"], stop_reason=s.get("stop_reason"),
                sim_time_s=s["sim_time_s"], wall_time_s=s["wall_time_s"])


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def _table(rows: list[dict]) -> str:
    cols = ("case", "sampling", "final_error_px", "settling_time_norm_s", "max_overshoot_px", "peak_voltage_v",
            "diverged", "stop_reason")
    head = "| case | sampling | final ‖ỹ‖ (px) | ‖ỹ‖ ≤ 5 px from (s) | max overshoot (px) | peak |v| (V) | diverged | stop reason |"
    lines = [head, "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def _plot(study: str, rows: list[dict], xs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for samp, marker in (("continuous", "o-"), ("multirate", "s--"), ("thesis", "^:")):
        rs = [r for r in rows if r["sampling"] == samp]
        if not rs:
            continue
        x = [xs[r["case"]] for r in rs]
        y = [max(r["final_error_px"] or 1e4, 1e-2) for r in rs]
        ax.semilogy(x, y, marker, label=samp)
        for xi, yi, r in zip(x, y, rs):
            if r["diverged"]:
                ax.plot(xi, yi, "rx", ms=10)
    ax.axhline(5.0, color="0.6", lw=0.8)
    ax.set_ylabel("final ‖ỹ‖ (px)")
    ax.set_title(f"robustness: {study} (red x: stopped / diverged)")
    if study == "position":
        ax.set_xticks(range(len(xs)))
        ax.set_xticklabels(list(xs), rotation=60, ha="right", fontsize=7)
    else:
        ax.set_xlabel({"angle": "θ1 − θ'1 (deg)", "roll2": "θ2 (deg)", "noise": "pixel noise σ (px)",
                       "drops": "frame drop probability", "view": "case"}[study])
        if study == "view":
            ax.set_xticks(list(xs.values()))
            ax.set_xticklabels(list(xs), fontsize=7)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--studies", default=",".join(STUDIES))
    ap.add_argument("--samplings", default="continuous,multirate")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--measurement", choices=MEASUREMENTS, default="closed-form")
    args = ap.parse_args(argv)
    studies = [s for s in args.studies.split(",") if s]
    for s in studies:
        if s not in STUDIES:
            ap.error(f"unknown study {s!r}; choose from {','.join(STUDIES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    base = ServoConfig(test="one", measurement=args.measurement, seconds=args.seconds, log_every=20)
    results = {}
    for study in studies:
        rows, xs = [], {}
        t0 = time.perf_counter()
        for label, x, changes in _cases(study):
            xs[label] = x
            for samp in args.samplings.split(","):
                s = run_servo(replace(base, sampling=samp, **changes)).summary
                rows.append(_row(label, samp, s))
                print(f"{study:9s} {label:40s} {samp:11s} final {_fmt(s['final_error_px']):>8s} px"
                      + (f"  STOP: {s['stop_reason']}" if s["diverged"] else ""), flush=True)
        (args.out / f"{study}.md").write_text(_table(rows))
        _plot(study, rows, xs, args.out / f"robustness_{study}.png")
        results[study] = dict(rows=rows, wall_time_s=time.perf_counter() - t0)
    write_json(args.out / "robustness.json", results, indent=2)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

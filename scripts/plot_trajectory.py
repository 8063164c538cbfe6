#!/usr/bin/env python3
"""Trajectory plot of one landing: python3 scripts/plot_trajectory.py REPORT_DIR

Reads REPORT_DIR/trajectory.csv and REPORT_DIR/summary.json (written by lidar-hil-land) and
writes REPORT_DIR/trajectory.png: altitude against time, the ground track with the planned,
redesignated and touchdown sites, speeds against time, and thrust and mass against time.
"""
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(report_dir: Path) -> int:
    rows = list(csv.DictReader((report_dir / "trajectory.csv").open()))
    summary = json.loads((report_dir / "summary.json").read_text())
    if not rows:
        print(f"{report_dir}/trajectory.csv has no rows", file=sys.stderr)
        return 1
    col = {k: [float(r[k]) for r in rows] for k in rows[0]}
    site = summary["planned_site_m"]
    t = col["time_s"]
    alt = [z - 1.0 - site[2] for z in col["z_m"]]  # footpads above the planned site
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    fig.suptitle(
        f"lidar-hil landing, seed {summary['config']['scene']['seed']}, rock density "
        f"{summary['config']['scene']['rock_density']}: "
        + (
            "landed safely"
            if summary.get("truly_safe")
            else "no touchdown"
            if not summary.get("landed")
            else "landed hard ("
            + summary["truth"]["beyond_touchdown_limits"]
            + ")"
            if not summary["truth"].get("within_touchdown_limits", True)
            else "landed on a hazard"
        )
        + f", {summary['redesignations']} redesignations, {summary['propellant_used_kg']:.1f} kg"
    )
    a = ax[0][0]
    a.plot(t, alt)
    for s in summary["scans"]:
        if s["retarget"]:
            a.axvline(s["start_time_s"], color="tab:red", lw=0.8, alpha=0.6)
    a.set_xlabel("time [s]")
    a.set_ylabel("altitude of the footpads above the planned site [m]")
    a.set_title("altitude (red: scans that caused a redesignation)")
    a.grid(True)

    a = ax[0][1]
    a.plot(col["x_m"], col["y_m"], label="ground track")
    a.plot(site[0], site[1], "kx", ms=10, label="planned site")
    for s in summary["scans"]:
        if s["retarget"]:
            a.plot(s["site_after_m"][0], s["site_after_m"][1], "r+", ms=10)
    if "touchdown" in summary:
        td = summary["touchdown"]["footpad_centroid_m"]
        a.plot(td[0], td[1], "go", ms=8, label="touchdown")
    a.plot([], [], "r+", label="redesignated sites")
    a.set_xlabel("x (east) [m]")
    a.set_ylabel("y (north) [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.set_title("ground track")
    a.legend(loc="best", fontsize=8)
    a.grid(True)

    a = ax[1][0]
    horizontal = [(vx * vx + vy * vy) ** 0.5 for vx, vy in zip(col["vx_mps"], col["vy_mps"])]
    a.plot(t, [-v for v in col["vz_mps"]], label="descent rate")
    a.plot(t, horizontal, label="horizontal speed")
    a.set_xlabel("time [s]")
    a.set_ylabel("speed [m/s]")
    a.set_title("speeds")
    a.legend()
    a.grid(True)

    a = ax[1][1]
    thrust = [(x * x + y * y + z * z) ** 0.5 for x, y, z in zip(col["fx_n"], col["fy_n"], col["fz_n"])]
    a.plot(t, thrust, label="thrust")
    a.set_xlabel("time [s]")
    a.set_ylabel("thrust magnitude [N]")
    b = a.twinx()
    b.plot(t, col["mass_kg"], color="tab:orange", label="mass")
    b.set_ylabel("mass [kg]")
    a.set_title("thrust and mass")
    a.grid(True)
    fig.tight_layout()
    fig.savefig(report_dir / "trajectory.png", dpi=90)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(Path(sys.argv[1])))

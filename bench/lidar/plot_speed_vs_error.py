#!/usr/bin/python3
"""Speed against error of the lidar beam-bundle model, from lidar_scan_bench --json.

usage: lidar_scan_bench --json > scan.jsonl
       plot_speed_vs_error.py scan.jsonl speed_vs_error.png

One series per scene and view: CPU time per 100 x 100 scan [ms] against the RMS range error
relative to a 1000-ray bundle [mm]; each point labelled with its case (rays per pulse).
"""
import json
import sys
from collections import defaultdict

try:
    import matplotlib
except ImportError:  # pragma: no cover
    sys.exit("plot_speed_vs_error.py needs matplotlib (Debian: python3-matplotlib, run with "
             "/usr/bin/python3)")

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    series = defaultdict(list)
    with open(argv[1], encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line.startswith("{"):
                continue
            row = json.loads(line)
            if row.get("metric") != "time_per_scan" or "rms_error_m" not in row:
                continue
            scene, view, case = row["case"].split("/")
            series[(scene, view)].append(
                (row["value"], 1e3 * row["rms_error_m"], case, row["rays_per_pulse"]))
    if not series:
        print("no time_per_scan rows with rms_error_m in " + argv[1], file=sys.stderr)
        return 1
    fig, ax = plt.subplots(figsize=(13, 6))
    markers = ["o", "s", "^", "D"]
    for k, ((scene, view), pts) in enumerate(sorted(series.items())):
        fixed = sorted(p for p in pts if p[2].startswith("bundle_"))
        adaptive = [p for p in pts if p[2].startswith("adaptive_")]
        line, = ax.plot([p[0] for p in fixed], [max(p[1], 1e-3) for p in fixed],
                        marker=markers[k % 4], linestyle="-", label=f"{scene}, {view}")
        for t, e, case, _ in fixed:
            ax.annotate(case.replace("bundle_", "") + " rays", (t, max(e, 1e-3)),
                        textcoords="offset points", xytext=(4, 4), fontsize=7)
        if adaptive:
            ax.scatter([p[0] for p in adaptive], [max(p[1], 1e-3) for p in adaptive],
                       marker="x", s=60, color=line.get_color(),
                       label=f"{scene}, {view}: adaptive (mean rays/pulse: "
                             + ", ".join(f"{p[3]:.1f}" for p in adaptive) + ")")
    ax.axvline(10.0, color="grey", linestyle=":", label="10 ms target (19 rays)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("CPU time per 100 x 100 scan, one core [ms]")
    ax.set_ylabel("RMS range error vs 1000-ray bundle [mm]")
    ax.set_title("Lidar beam bundle (Table 1 scan, 500 m): speed against error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(argv[2], dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

#!/usr/bin/python3
"""Plots hazard_accuracy_bench --json output as the paper's Fig. 11: safe-site detection and
safe-selection probability (95% intervals) per plane-fit variant against altitude, scan
resolution and range noise, plus the speed-against-accuracy panel at the nominal point.

usage: plot_fig11.py RESULTS.jsonl OUT.png
"""
import collections
import json
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SWEEPS = [("altitude", "altitude", "lidar altitude [m]"),
          ("resolution", "samples", "scan resolution [samples per line]"),
          ("noise", "noise", "range noise sigma [m]")]
METRICS = [("safe_detection_per_scan", "safe-site detection (mean per scan)"),
           ("safe_selection_probability_all_scans", "safe-selection probability (all scans)")]


def main(path, out):
    rows = [json.loads(line) for line in open(path) if line.strip()]
    data = collections.defaultdict(dict)  # (sweep, variant, metric) -> {x: (v, lo, hi)}
    times = {}
    for r in rows:
        parts = r["case"].split("/")
        if len(parts) != 3 or "_vs_" in parts[2]:
            continue
        sweep, params, variant = parts
        p = dict(kv.split("=") for kv in params.split(","))
        if r["metric"] == "cpu_time_per_scan" and sweep == "nominal":
            times[variant] = r["value"]
        for key, _, _ in SWEEPS:
            if sweep == key:
                x = float(p[dict((s, f) for s, f, _ in SWEEPS)[key]])
                data[(sweep, variant, r["metric"])][x] = (r["value"], r.get("ci95_lo", r["value"]),
                                                         r.get("ci95_hi", r["value"]))
    variants = sorted({k[1] for k in data})
    fig, axes = plt.subplots(2, 4, figsize=(18, 8))
    for col, (sweep, _, label) in enumerate(SWEEPS):
        for row, (metric, mlabel) in enumerate(METRICS):
            ax = axes[row][col]
            for v in variants:
                pts = sorted(data.get((sweep, v, metric), {}).items())
                if not pts:
                    continue
                xs = [x for x, _ in pts]
                ys = [y[0] for _, y in pts]
                lo = [y[0] - y[1] for _, y in pts]
                hi = [y[2] - y[0] for _, y in pts]
                ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=v)
            ax.set_xlabel(label)
            ax.set_ylabel(mlabel)
            ax.set_ylim(0, 1.05)
            ax.grid(True, alpha=0.3)
            if sweep == "resolution":
                ax.set_xscale("log", base=2)
    ax = axes[0][3]
    for v in variants:
        nominal = [r for r in rows if r["case"].startswith("nominal/") and r["case"].endswith("/" + v)]
        det = next((r["value"] for r in nominal if r["metric"] == "false_safe_fraction"), None)
        if v in times and det is not None:
            ax.scatter([times[v]], [det], s=60, label=v)
            ax.annotate(v, (times[v], det))
    ax.set_xlabel("CPU time per scan at nominal [ms]")
    ax.set_ylabel("false-safe fraction of cells marked safe")
    ax.grid(True, alpha=0.3)
    axes[1][3].axis("off")
    axes[0][0].legend()
    fig.suptitle("Hazard detection per scan on the real lidar model against ground truth "
                 "(cf. paper Fig. 11); 95% intervals")
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])

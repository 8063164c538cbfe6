#!/usr/bin/python3
"""Writes the project report: one HTML page with PNG plots that gathers the Monte Carlo campaigns
(the paper's Table 2 and Fig. 11 reproduced, per hazard-detection variant), the speed-against-error
tables and plots of the lidar, hazard and guidance benchmarks, the link throughput and bus-load
tables, and the machine and version they came from.

usage: make_report.py --out DIR [--bench FILE.jsonl ...] [--campaign SUMMARY.json ...]
                      [--machine MACHINE.json]

Every benchmark file holds the project's JSON lines ({"bench", "case", "metric", "value", "unit",
...}); every campaign summary is the JSON that `lidar-hil-campaign summary --json` prints. Each
plot is checked before it is written: every axis carries a label with its unit in brackets, or
the report is not written (exit status 1, naming the plot).
"""
import argparse
import collections
import datetime
import html
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# The paper's Table 2: safe landing probability against Golombek-Rapp rock density k (~100 runs).
PAPER_TABLE2 = {0.10: 1.00, 0.15: 0.98, 0.20: 0.93}
TARGET_SAFE_LANDING_AT_020 = 0.99


class ReportError(Exception):
    pass


def check_axes(fig, name):
    """Refuses a plot whose axes lack a label with a unit ("... [unit]")."""
    for ax in fig.get_axes():
        if not ax.has_data() and not ax.patches and not ax.lines:
            continue
        for which, label in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())):
            if not label.strip():
                raise ReportError(f"plot {name}: the {which} axis has no label")
            if "[" not in label or "]" not in label:
                raise ReportError(f"plot {name}: the {which} axis label '{label}' has no [unit]")


class Report:
    def __init__(self, out):
        self.out = out
        self.sections = []  # (title, html)
        self.figures = []   # file names, with their axis labels, for the manifest
        self.missing = []   # what the report could not show, and why
        os.makedirs(out, exist_ok=True)

    def figure(self, fig, name, caption):
        check_axes(fig, name)
        fig.tight_layout()
        path = os.path.join(self.out, name)
        fig.savefig(path, dpi=110)
        labels = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.get_axes() if ax.has_data()]
        plt.close(fig)
        self.figures.append({"file": name, "axes": labels, "caption": caption})
        return (f'<figure><img src="{html.escape(name)}" alt="{html.escape(caption)}">'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>")

    def section(self, title, body):
        self.sections.append((title, body))

    def note_missing(self, what, why):
        self.missing.append((what, why))


def table(header, rows, cls=""):
    out = [f'<table class="{cls}"><thead><tr>']
    out += [f"<th>{html.escape(str(h))}</th>" for h in header]
    out.append("</tr></thead><tbody>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def fmt(v, digits=4):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v == 0 or (1e-3 <= abs(v) < 1e6):
            return f"{v:.{digits}g}"
        return f"{v:.3e}"
    return html.escape(str(v))


def interval(lo, hi):
    return f"[{fmt(lo, 3)}, {fmt(hi, 3)}]"


# ---------------------------------------------------------------------------------------------
# Loading

def load_bench(paths):
    """Rows by bench name. When several files hold the same bench, the last file given wins."""
    by_bench = collections.OrderedDict()
    sources = {}
    for path in paths:
        rows = []
        with open(path) as f:
            for n, line in enumerate(f, 1):
                line = line.strip()
                if not line or not line.startswith("{"):
                    continue
                try:
                    r = json.loads(line)
                except json.JSONDecodeError as e:
                    raise ReportError(f"{path}:{n}: not JSON ({e})")
                if not all(k in r for k in ("bench", "case", "metric", "value")):
                    raise ReportError(f"{path}:{n}: a row needs bench, case, metric and value")
                rows.append(r)
        # Rows measured in another environment (the VM rig: "under emulation") are a bench of
        # their own, so that host and VM figures sit side by side rather than replace each other.
        def key(r):
            env = r.get("environment")
            return f"{r['bench']} ({env})" if env and env != "host" else r["bench"]
        for name in sorted({key(r) for r in rows}):
            by_bench[name] = [r for r in rows if key(r) == name]
            sources[name] = path
    return by_bench, sources


def load_campaigns(paths):
    out = []
    for path in paths:
        with open(path) as f:
            try:
                s = json.load(f)
            except json.JSONDecodeError as e:
                raise ReportError(f"{path}: not JSON ({e})")
        s["_file"] = path
        out.append(s)
    return out


def value(rows, case, metric):
    for r in rows:
        if r["case"] == case and r["metric"] == metric:
            return r
    return None


# ---------------------------------------------------------------------------------------------
# Campaign sections (Table 2, Fig. 11, variants)

def point_param(point, *names):
    params = point.get("params", {})
    for n in names:
        if n in params:
            return params[n]
    return None


def proportion(point, *names):
    """{successes, n, p, wilson95, clopper_pearson95} of the first outcome present."""
    props = point.get("proportions", {})
    for n in names:
        if n in props:
            return props[n]
    return None


def mean_value(point, *names):
    """{n, mean, mean_t95, p05, p50, p95, min, max} of the first outcome present."""
    vals = point.get("values", {})
    for n in names:
        if n in vals:
            return vals[n]
    return None


def variant_of(campaign, point):
    return (point_param(point, "fsw.hazard_variant", "variant", "hazard_variant")
            or campaign.get("base", {}).get("fsw", {}).get("hazard_variant")
            or "per_cell_robust (default)")


def wall_per_1000(campaign):
    best = [t for t in campaign.get("throughput", []) if t.get("runs", 0) > 0]
    return ", ".join(f"{t['runner']} ×{t['jobs']}: {fmt(t['wall_per_1000_s'], 4)} s"
                     for t in best) or "—"


def table2_series(landing):
    """{variant: [(rock density, truly_safe proportion)] sorted by density} over the landing
    campaigns. Where two campaigns fly the same point (table2 and table2_variants share
    per_cell_robust), the one with more landings stands for it."""
    best = collections.defaultdict(dict)
    for c in landing:
        for p in c.get("points", []):
            k = point_param(p, "scene.rock_density")
            s = proportion(p, "truly_safe")
            if k is None or not s or not s["n"]:
                continue
            held = best[variant_of(c, p)].get(float(k))
            if held is None or s["n"] > held["n"]:
                best[variant_of(c, p)][float(k)] = s
    return {v: sorted(by_k.items()) for v, by_k in best.items()}


def campaign_table2(rep, campaigns):
    landing = [c for c in campaigns if c.get("kind") == "landing" and
               any(proportion(p, "truly_safe") and
                   point_param(p, "scene.rock_density") is not None for p in c.get("points", []))]
    if not landing:
        rep.note_missing("Table 2 (safe landing against rock density)",
                         "no landing campaign over scene.rock_density was given (campaigns/)")
        return
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    body = []
    series = table2_series(landing)
    rows = []
    for c in landing:
        for p in c["points"]:
            k = point_param(p, "scene.rock_density")
            s = proportion(p, "truly_safe")
            if k is None or not s or not s["n"]:
                continue
            variant = variant_of(c, p)
            paper = next((r["value"] for r in p.get("reference", [])
                          if r.get("outcome") == "truly_safe"), None)
            landed = proportion(p, "landed")
            miss = mean_value(p, "miss_distance_m")
            rows.append([html.escape(c.get("name", "?")), html.escape(variant), fmt(float(k), 3),
                         f"{s['successes']} / {s['n']}", fmt(s["p"], 4),
                         interval(*s["wilson95"]), interval(*s["clopper_pearson95"]),
                         fmt(paper, 3), fmt(landed["p"], 4) if landed else "—",
                         fmt(miss["mean"], 3) if miss else "—"])
        body.append(f"<p>Campaign <code>{html.escape(c.get('name', '?'))}</code> "
                    f"(definition {html.escape(str(c.get('definition_hash', '?'))[:12])}, git "
                    f"<code>{html.escape(str(c.get('git_commit', '?'))[:12])}</code>): wall time "
                    f"per 1 000 landings — {wall_per_1000(c)}; one run after another "
                    f"{fmt(c.get('serial_wall_per_1000_s'), 4)} s.</p>")
    for variant, pts in sorted(series.items()):
        ax.errorbar([k for k, _ in pts], [s["p"] for _, s in pts],
                    yerr=[[s["p"] - s["wilson95"][0] for _, s in pts],
                          [s["wilson95"][1] - s["p"] for _, s in pts]],
                    marker="o", capsize=3, label=f"lidar-hil, {variant} (95% Wilson)")
    ks = sorted(PAPER_TABLE2)
    ax.plot(ks, [PAPER_TABLE2[k] for k in ks], "ks", markersize=8, label="paper, Table 2 (~100 runs)")
    ax.axhline(TARGET_SAFE_LANDING_AT_020, color="tab:red", ls=":", lw=1,
               label=f"target at k = 0.20 ({TARGET_SAFE_LANDING_AT_020})")
    ax.set_xlabel("rock density k [fraction of area covered by rocks]")
    ax.set_ylabel("safe landing probability [fraction of landings]")
    ax.set_ylim(min(0.8, ax.get_ylim()[0]), 1.005)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    img = rep.figure(fig, "table2.png", "Safe landing probability of the full closed loop against "
                     "rock density, with the paper's Table 2 (where two campaigns hold a point, "
                     "the one with more landings)")
    tab = table(["campaign", "variant", "rock density k", "safe / landings", "P(safe landing)",
                 "95% Wilson", "95% Clopper–Pearson", "paper", "P(landed)", "mean miss [m]"], rows)
    rep.section("Table 2 — safe landing against rock density", img + tab + "".join(body))


def other_landing_campaigns(rep, campaigns):
    """Landing campaigns over anything but rock density (e.g. the roughness margin), as tables."""
    body = []
    for c in campaigns:
        if c.get("kind") != "landing":
            continue
        pts = [p for p in c.get("points", []) if point_param(p, "scene.rock_density") is None
               and proportion(p, "truly_safe") and proportion(p, "truly_safe")["n"]]
        if not pts:
            continue
        base = c.get("base", {})
        rows = []
        for p in pts:
            s = proportion(p, "truly_safe")
            miss = mean_value(p, "miss_distance_m")
            rows.append([html.escape(p.get("label", "?")), f"{s['successes']} / {s['n']}",
                         fmt(s["p"], 4), interval(*s["wilson95"]),
                         interval(*s["clopper_pearson95"]),
                         fmt(miss["mean"], 3) if miss else "—"])
        body.append(f"<h3>{html.escape(c.get('name', '?'))}</h3><p>Base: <code>"
                    f"{html.escape(json.dumps(base))}</code>; git <code>"
                    f"{html.escape(str(c.get('git_commit', '?'))[:12])}</code>; wall time per "
                    f"1 000 landings — {wall_per_1000(c)}.</p>")
        body.append(table(["point", "safe / landings", "P(safe landing)", "95% Wilson",
                           "95% Clopper–Pearson", "mean miss [m]"], rows))
    if body:
        rep.section("Other landing campaigns", "".join(body))


FIG11_SWEEPS = [
    (("altitude_m", "lidar.altitude_m"), 500.0, "lidar altitude [m]"),
    (("resolution", "lidar.resolution"), 100.0, "scan resolution [samples per line]"),
    (("range_noise_m", "lidar.range_noise_m"), 0.02, "range noise σρ [m]"),
]


def on_nominal_except(point, col):
    for i, (names, nominal, _) in enumerate(FIG11_SWEEPS):
        if i == col:
            continue
        v = point_param(point, *names)
        if v is not None and abs(float(v) - nominal) > 1e-9 * max(1.0, nominal):
            return False
    return True


# The paper gives Fig. 11 as a plot only; its text describes the trends (ERRATA item 8). These are
# its words, the reference each sweep is read against.
FIG11_PAPER_TRENDS = [
    "Poor at very low altitude (the scanned terrain may hold no safe place to land), better at "
    "moderate altitude, dropping off at high altitude (the laser footprint grows with altitude).",
    "As resolution increases the sample spacing decreases, more hazards are detected and hazard "
    "avoidance performs better.",
    "Range noise is one of the three parameters investigated; the text describes no trend.",
]


def false_safe_share(point):
    """Mean false-safe sites over mean marked-safe sites of a scan point; None without them."""
    marked = mean_value(point, "marked_safe_sites")
    false_safe = mean_value(point, "false_safe_sites")
    if not marked or not false_safe or marked["mean"] <= 0:
        return None
    return false_safe["mean"] / marked["mean"]


def fig11_trend(vp, unit):
    """One line on how a variant's sweep moves: detection at the ends and its peak, the lowest
    selection probability, the false-safe share at both ends, and at the sweep's start how often
    a scan held a truly safe site and how often the detector chose one."""
    first, last = vp[0], vp[-1]

    def at(t):
        return f"{fmt(t[0])} {unit}"

    peak = max(vp, key=lambda t: t[1]["mean"])
    worst = min(vp, key=lambda t: t[2]["p"])
    text = (f"P(detect safe) {fmt(first[1]['mean'], 2)} at {at(first)}, peak "
            f"{fmt(peak[1]['mean'], 2)} at {at(peak)}, {fmt(last[1]['mean'], 2)} at {at(last)}; "
            f"P(selected safe) lowest {fmt(worst[2]['p'], 3)} "
            f"({worst[2]['successes']} / {worst[2]['n']}) at {at(worst)}")
    shares = [false_safe_share(t[3]) for t in (first, last)]
    if None not in shares:
        text += (f"; share of the marked sites truly hazardous {fmt(shares[0], 2)} at "
                 f"{at(first)}, {fmt(shares[1], 2)} at {at(last)}")
    held = proportion(first[3], "any_truly_safe")
    found = proportion(first[3], "site_found")
    if held is not None and found is not None and held["n"]:
        text += (f"; at {at(first)} a truly safe site was in view in {held['successes']} / "
                 f"{held['n']} scans and a site was chosen in {found['successes']} / {found['n']}")
    return text


def campaign_fig11(rep, campaigns):
    scans = [c for c in campaigns if c.get("kind") == "scan"]
    if not scans:
        rep.note_missing("Fig. 11 (single-scan hazard avoidance)",
                         "no scan campaign was given (campaigns/fig11*.json)")
        return
    fig, axes = plt.subplots(2, 3, figsize=(15, 8), squeeze=False)
    rows = []
    trends = []
    for col, (names, _, xlabel) in enumerate(FIG11_SWEEPS):
        series = collections.defaultdict(list)
        for c in scans:
            for p in c.get("points", []):
                x = point_param(p, *names)
                det = mean_value(p, "safe_site_detection")
                sel = proportion(p, "selected_truly_safe")
                if x is None or det is None or sel is None or not on_nominal_except(p, col):
                    continue
                series[variant_of(c, p)].append((float(x), det, sel, p))
        for variant, vp in sorted(series.items()):
            vp.sort(key=lambda t: t[0])
            unit = xlabel.split("[")[-1].rstrip("]")
            trends.append([html.escape(xlabel), html.escape(FIG11_PAPER_TRENDS[col]),
                           html.escape(variant), html.escape(fig11_trend(vp, unit))])
            xs = [t[0] for t in vp]
            axes[0][col].errorbar(xs, [d["mean"] for _, d, _, _ in vp],
                                  yerr=[[d["mean"] - d["mean_t95"][0] for _, d, _, _ in vp],
                                        [d["mean_t95"][1] - d["mean"] for _, d, _, _ in vp]],
                                  marker="o", capsize=3, label=variant)
            axes[1][col].errorbar(xs, [s["p"] for _, _, s, _ in vp],
                                  yerr=[[s["p"] - s["wilson95"][0] for _, _, s, _ in vp],
                                        [s["wilson95"][1] - s["p"] for _, _, s, _ in vp]],
                                  marker="o", capsize=3, label=variant)
            for x, d, s, p in vp:
                t = mean_value(p, "detection_time_ms")
                marked = mean_value(p, "marked_safe_sites")
                share = false_safe_share(p)
                rows.append([xlabel.split(" [")[0], fmt(x), html.escape(variant),
                             fmt(d["mean"], 3), interval(*d["mean_t95"]),
                             fmt(marked["mean"], 4) if marked else "—",
                             fmt(share, 3) if share is not None else "—",
                             f"{s['successes']} / {s['n']}", fmt(s["p"], 3),
                             interval(*s["wilson95"]), fmt(t["mean"], 3) if t else "—"])
        for r, ylabel in ((0, "safe-site detection probability [fraction of safe cells]"),
                          (1, "safe landing probability [fraction of scans]")):
            ax = axes[r][col]
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.set_ylim(0, 1.02)
            ax.grid(True, alpha=0.3)
            if ax.lines:
                ax.legend(fontsize=7)
    if not rows:
        plt.close(fig)
        rep.note_missing("Fig. 11", "the scan campaigns hold no sweep over altitude, resolution "
                         "or range noise")
        return
    img = rep.figure(fig, "fig11.png",
                     "The paper's Fig. 11 reproduced: single-scan safe-site detection and safe "
                     "landing (selection) probability against lidar altitude, scan resolution and "
                     "range noise, per hazard-detection variant, 95% intervals")
    rep.section("Fig. 11 — single-scan hazard avoidance against lidar parameters",
                img + "<p>The paper prints Fig. 11 as a plot without values; its text describes "
                "the trends. Each sweep against those words:</p>"
                + table(["sweep", "the paper (text)", "variant", "here"], trends)
                + "<p>Marked safe: sites the detector called safe per scan (mean); of them "
                "truly hazardous: the mean count of those the truth calls hazardous (false "
                "safe) over the mean count marked. A variant that detects less can still be the "
                "better one.</p>"
                + table(["sweep", "value", "variant", "P(detect safe)", "95% t interval",
                         "marked safe [sites per scan]", "of them truly hazardous",
                         "safe / scans", "P(selected safe)", "95% Wilson",
                         "detection time [ms]"], rows))


# ---------------------------------------------------------------------------------------------
# Benchmark sections

def bench_rows_table(rows, limit=None):
    extra_keys = []
    for r in rows:
        for k in r:
            if k not in ("bench", "case", "metric", "value", "unit", "env") and k not in extra_keys:
                extra_keys.append(k)
    out = []
    for r in rows[:limit]:
        extras = ", ".join(f"{k}={fmt(r[k])}" for k in extra_keys if k in r)
        out.append([html.escape(r["case"]), html.escape(r["metric"]), fmt(r["value"]),
                    html.escape(str(r.get("unit", ""))), extras])
    return table(["case", "metric", "value", "unit", "more"], out, "rows")


def lidar_section(rep, bench):
    body = []
    trace = bench.get("lidar_trace")
    if trace:
        views = [r["case"] for r in trace if r["metric"] == "rays_per_s_embree"]
        ours = {v: value(trace, v, "rays_per_s_bilinear_vs_embree") for v in views}
        if views and all(ours.values()):
            fig, ax = plt.subplots(figsize=(7, 4))
            xs = range(len(views))
            ax.bar([x - 0.2 for x in xs], [ours[v]["ours"] for v in views], 0.4,
                   label="lidar-hil tracer (bilinear patches)")
            ax.bar([x + 0.2 for x in xs], [ours[v]["embree"] for v in views], 0.4,
                   label="Embree 3 grid, robust")
            ax.set_xticks(list(xs), views)
            ax.set_xlabel("view of the 25 M-cell terrain [view]")
            ax.set_ylabel("rays per second, one core [rays/s]")
            ax.legend(fontsize=8)
            ax.grid(True, axis="y", alpha=0.3)
            body.append(rep.figure(fig, "lidar_trace.png",
                                   "Ray casting speed against Intel Embree 3, same rays, same binary"))
            body.append(table(["view", "ours [rays/s]", "Embree [rays/s]", "ratio (target ≥ 5)"],
                              [[v, fmt(ours[v]["ours"]), fmt(ours[v]["embree"]),
                                fmt(ours[v]["ratio"], 3)] for v in views]))
        else:
            rep.note_missing("lidar ray-casting plot", "lidar_trace rows lack the Embree comparison")
    scan = bench.get("lidar_scan")
    if scan:
        pts = collections.defaultdict(dict)
        for r in scan:
            pts[r["case"]][r["metric"]] = r["value"]
        groups = collections.defaultdict(list)
        for case, m in pts.items():
            if "time_per_scan" in m and "rms_range_error_vs_1000_rays" in m:
                scene_view = case.rsplit("/", 1)[0]
                groups[scene_view].append((case.rsplit("/", 1)[-1], m))
        if groups:
            fig, ax = plt.subplots(figsize=(7.5, 4.8))
            rows = []
            for g, cases in sorted(groups.items()):
                cases.sort(key=lambda t: t[1]["time_per_scan"])
                ax.plot([m["time_per_scan"] for _, m in cases],
                        [max(1e-3, 1000 * m["rms_range_error_vs_1000_rays"]) for _, m in cases],
                        marker="o", label=g)
                for name, m in cases:
                    short = name.replace("bundle_", "").replace("adaptive_", "a").replace("_tol_", "/")
                    ax.annotate(short, (m["time_per_scan"],
                                        max(1e-3, 1000 * m["rms_range_error_vs_1000_rays"])),
                                fontsize=6, xytext=(3, 3), textcoords="offset points")
                    rows.append([g, name, fmt(m.get("rays_per_pulse"), 3),
                                 fmt(m["time_per_scan"], 3),
                                 fmt(1000 * m["rms_range_error_vs_1000_rays"], 3),
                                 fmt(1000 * m.get("max_range_error_vs_1000_rays", float("nan")), 3)])
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("CPU time per 100×100 scan, one core [ms]")
            ax.set_ylabel("RMS range error against a 1000-ray bundle [mm]")
            ax.set_title("labels: rays per pulse; aN/tol = adaptive bundle of N rays", fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
            body.append(rep.figure(fig, "lidar_speed_vs_error.png",
                                   "Lidar range model: speed against error for bundle sizes and "
                                   "the adaptive bundle"))
            body.append(table(["scene / view", "case", "rays per pulse", "ms per scan",
                               "RMS error [mm]", "max error [mm]"], rows))
    if body:
        rep.section("Lidar — ray casting and the range model, speed against error", "".join(body))


def hazard_section(rep, bench):
    body = []
    timing = bench.get("hazard_timing")
    if timing:
        rows = [r for r in timing if r["metric"] in ("time_per_scan", "cpu_time_per_scan",
                                                   "real_time_per_scan")]
        if rows:
            cases = sorted({r["case"] for r in rows})
            fig, ax = plt.subplots(figsize=(7.5, 4.5))
            ax.barh(range(len(cases)), [value(rows, c, rows[0]["metric"])["value"] for c in cases])
            ax.set_yticks(range(len(cases)), cases, fontsize=7)
            ax.set_xscale("log")
            ax.set_xlabel(f"time per scan, one core [{rows[0].get('unit', 'ms')}]")
            ax.set_ylabel("scan size / variant [case]")
            ax.axvline(2.0, color="tab:red", ls=":", label="target 100×100: 2 ms")
            ax.axvline(30.0, color="tab:purple", ls=":", label="target 400×400: 30 ms")
            ax.legend(fontsize=7)
            ax.grid(True, axis="x", alpha=0.3)
            body.append(rep.figure(fig, "hazard_timing.png",
                                   "Hazard detection time per scan (samples to site) per variant"))
        body.append(bench_rows_table(timing))
    acc = bench.get("hazard_accuracy")
    if acc:
        nominal = [r for r in acc if r["case"].startswith("nominal/")]
        by_variant = collections.defaultdict(dict)
        for r in nominal:
            by_variant[r["case"].split("/")[-1]][r["metric"]] = r
        pts = [(v, m) for v, m in by_variant.items()
               if "cpu_time_per_scan" in m and "safe_selection_probability" in m]
        if pts:
            fig, ax = plt.subplots(figsize=(7, 4.5))
            for v, m in pts:
                t = m["cpu_time_per_scan"]["value"]
                for metric, mk in (("safe_detection_probability", "o"),
                                   ("safe_selection_probability", "s")):
                    if metric in m:
                        ax.plot([t], [m[metric]["value"]], mk, label=f"{v}: {metric.split('_')[1]}")
            ax.set_xlabel(f"CPU time per scan [{pts[0][1]['cpu_time_per_scan'].get('unit', 'ms')}]")
            ax.set_ylabel("probability at Table 1 nominal [fraction]")
            ax.set_ylim(0, 1.02)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
            body.append(rep.figure(fig, "hazard_time_vs_accuracy.png",
                                   "Hazard-detection variants: time against accuracy at the "
                                   "Table 1 nominal"))
        body.append("<details><summary>all hazard accuracy rows</summary>"
                    + bench_rows_table(acc) + "</details>")
    if body:
        rep.section("Hazard detection — time and accuracy per variant", "".join(body))


def guidance_section(rep, bench):
    body = []
    fuel = bench.get("guidance_fuel_vs_optimum")
    if fuel:
        rows = [r for r in fuel if r["metric"] == "approach_propellant" and "baseline_value" in r]
        if rows:
            fig, ax = plt.subplots(figsize=(6, 5))
            laws = collections.defaultdict(list)
            for r in rows:
                laws[r["case"].split("/")[0]].append(r)
            for law, lrows in sorted(laws.items()):
                ax.plot([r["baseline_value"] for r in lrows], [r["value"] for r in lrows], "o",
                        ms=4, label=law)
            top = max(max(r["value"] for r in rows), max(r["baseline_value"] for r in rows))
            ax.plot([0, top], [0, top], "k:", lw=1, label="equal to the optimum")
            ax.set_xlabel("fuel-optimal propellant (GLPK linear programme) [kg]")
            ax.set_ylabel("lidar-hil guidance propellant [kg]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            body.append(rep.figure(fig, "guidance_fuel.png",
                                   "Guidance propellant against the fuel-optimal solution, per "
                                   "divert case"))
            ratios = sorted(r["ratio"] for r in rows if "ratio" in r)
            if ratios:
                body.append(f"<p>Propellant ratio to the optimum over {len(ratios)} cases: median "
                            f"{fmt(ratios[len(ratios) // 2], 3)}, max {fmt(ratios[-1], 3)}.</p>")
    closed = bench.get("guidance_closed_loop")
    if closed:
        body.append("<details><summary>guidance closed-loop rows</summary>"
                    + bench_rows_table(closed) + "</details>")
    if body:
        rep.section("Guidance — propellant against the optimum, touchdown errors", "".join(body))


def links_section(rep, bench):
    body = []
    link_sets = [n for n in bench if n.startswith("links")]
    if link_sets:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        rows = []
        offset = 0
        for name in link_sets:
            env = name[len("links"):].strip(" ()") or "host"
            per_case = collections.defaultdict(dict)
            for r in bench[name]:
                per_case[r["case"]][r["metric"]] = r["value"]
            cases = [c for c, m in per_case.items() if "max_sustained_samples" in m]
            ax.barh([offset + i for i in range(len(cases))],
                    [per_case[c]["max_sustained_samples"] for c in cases], label=env)
            for c in cases:
                m = per_case[c]
                rows.append([html.escape(env), html.escape(c), fmt(m["max_sustained_samples"]),
                             fmt(bool(m.get("zero_loss_at_10000_samples_per_s",
                                            m.get("zero_loss", 0)))),
                             fmt(m.get("latency_p50")), fmt(m.get("latency_p99")),
                             fmt(m.get("cpu_per_message")), fmt(m.get("cpu_per_message_saturated"))])
            offset += len(cases)
        labels = [r[1] + (" (VM)" if r[0] != "host" else "") for r in rows]
        ax.set_yticks(range(len(labels)), [html.unescape(x) for x in labels], fontsize=7)
        ax.set_xscale("log")
        ax.axvline(1e4, color="tab:red", ls=":", label="target 10 000 samples/s")
        ax.set_xlabel("zero-loss sustained rate [samples/s]")
        ax.set_ylabel("link [case]")
        ax.legend(fontsize=7)
        ax.grid(True, axis="x", alpha=0.3)
        body.append(rep.figure(fig, "links_rate.png", "Sustained lidar sample rate with zero loss "
                               "per link, on the host and in the VM rig (under emulation)"))
        body.append(table(["environment", "link", "zero-loss max [samples/s]",
                           "zero loss at 10 000 samples/s", "latency p50 [µs]",
                           "latency p99 [µs]", "CPU per message, paced [µs]",
                           "CPU per message, saturated [µs]"], rows))
    bus = [r for n in bench if n.startswith("bus_load") for r in bench[n]]
    if bus:
        body.append("<h3>Bus load at 10 000 samples/s, measured against the protocol's "
                    "arithmetic</h3>")
        body.append(table(["environment", "link", "measured load", "protocol, exact bits",
                           "ratio", "protocol, worst-case stuffing"],
                          [[html.escape(r.get("environment", "host")), html.escape(r["case"]),
                            fmt(r["value"]), fmt(r.get("protocol_exact")), fmt(r.get("ratio")),
                            fmt(r.get("protocol_worst_case"))] for r in bus]))
    proto = bench.get("protocols") or bench.get("protocols_codec")
    if proto:
        body.append("<h3>Protocol codecs</h3>" + bench_rows_table(proto))
    if body:
        rep.section("Links — throughput, latency, bus load", "".join(body))


def other_benches(rep, bench, shown):
    body = []
    for name, rows in bench.items():
        if name in shown:
            continue
        body.append(f"<details><summary>{html.escape(name)} ({len(rows)} rows)</summary>"
                    + bench_rows_table(rows) + "</details>")
    if body:
        rep.section("Other benchmarks", "".join(body))


# ---------------------------------------------------------------------------------------------

CSS = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }
th { background: #eee; }
figure { margin: 1em 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
code { background: #f4f4f4; padding: 0 0.2em; }
.missing { color: #a40; }
"""

# Marks the page once every image has loaded (or failed): the headless browser check reads it.
LOAD_CHECK = """
<script>
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src);
  document.body.setAttribute('data-images', String(imgs.length));
  document.body.setAttribute('data-broken-images', String(broken.length));
  document.getElementById('load-check').textContent =
      imgs.length + ' images, ' + broken.length + ' broken' + (broken.length ? ': ' + broken : '');
});
</script>
"""


def write_html(rep, machine, bench_sources, campaign_files):
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>lidar-hil report</title>",
             f"<style>{CSS}</style></head><body>", "<h1>lidar-hil report</h1>",
             f"<p>Written {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M UTC}. "
             "<span id='load-check'>images not checked (no JavaScript)</span></p>"]
    toc = "".join(f"<li><a href='#s{i}'>{html.escape(t)}</a></li>"
                  for i, (t, _) in enumerate(rep.sections))
    parts.append(f"<ol>{toc}<li><a href='#prov'>Machine, version and sources</a></li></ol>")
    if rep.missing:
        parts.append("<div class='missing'><b>Not in this report:</b><ul>"
                     + "".join(f"<li>{html.escape(w)}: {html.escape(y)}</li>"
                               for w, y in rep.missing) + "</ul></div>")
    for i, (t, b) in enumerate(rep.sections):
        parts.append(f"<h2 id='s{i}'>{html.escape(t)}</h2>{b}")
    parts.append("<h2 id='prov'>Machine, version and sources</h2>")
    parts.append(table(["item", "value"], [[html.escape(k), html.escape(str(v))]
                                           for k, v in machine.items()]))
    parts.append(table(["benchmark", "file"], [[html.escape(b), f"<code>{html.escape(p)}</code>"]
                                               for b, p in bench_sources.items()]))
    if campaign_files:
        parts.append(table(["campaign summary"], [[f"<code>{html.escape(p)}</code>"]
                                                  for p in campaign_files]))
    parts.append(LOAD_CHECK + "</body></html>")
    with open(os.path.join(rep.out, "index.html"), "w") as f:
        f.write("\n".join(parts))
    with open(os.path.join(rep.out, "figures.json"), "w") as f:
        json.dump(rep.figures, f, indent=1)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="report folder (index.html and PNGs)")
    ap.add_argument("--bench", nargs="*", default=[], help="benchmark JSON-lines files")
    ap.add_argument("--campaign", nargs="*", default=[], help="campaign summary JSON files")
    ap.add_argument("--machine", help="JSON object describing the machine and version")
    a = ap.parse_args(argv)
    try:
        bench, sources = load_bench(a.bench)
        campaigns = load_campaigns(a.campaign)
        machine = {}
        if a.machine:
            with open(a.machine) as f:
                machine = json.load(f)
        rep = Report(a.out)
        campaign_table2(rep, campaigns)
        other_landing_campaigns(rep, campaigns)
        campaign_fig11(rep, campaigns)
        lidar_section(rep, bench)
        hazard_section(rep, bench)
        guidance_section(rep, bench)
        links_section(rep, bench)
        for needed, names in (("lidar benchmarks", ("lidar_trace", "lidar_scan")),
                              ("hazard benchmarks", ("hazard_timing", "hazard_accuracy")),
                              ("guidance benchmarks", ("guidance_fuel_vs_optimum",
                                                       "guidance_closed_loop")),
                              ("link benchmarks", tuple(n for n in bench if n.startswith("links"))
                               or ("links",))):
            if not any(n in bench for n in names):
                rep.note_missing(needed, f"no rows of {', '.join(names)} were given "
                                 "(run the benchmark with --json; scripts/report.sh --run-benchmarks)")
        shown = {"lidar_trace", "lidar_scan", "hazard_timing", "hazard_accuracy",
                 "guidance_fuel_vs_optimum", "guidance_closed_loop", "protocols", "protocols_codec"}
        shown |= {n for n in bench if n.startswith("links") or n.startswith("bus_load")}
        other_benches(rep, bench, shown)
        write_html(rep, machine, sources, a.campaign)
    except (ReportError, OSError, KeyError) as e:
        print(f"make_report: {e}", file=sys.stderr)
        return 1
    print(f"make_report: {len(rep.figures)} plots, {len(rep.sections)} sections, "
          f"{len(rep.missing)} missing -> {os.path.join(a.out, 'index.html')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

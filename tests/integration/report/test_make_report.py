#!/usr/bin/python3
"""Tests of scripts/report/make_report.py: it refuses plots without labelled axes and units and
rows that are not the project's JSON lines, and it carries the campaign summary's numbers (from
lidar-hil-campaign) into the page unchanged.

usage: test_make_report.py SOURCE_DIR CAMPAIGN_CLI WORK_DIR
"""
import json
import os
import subprocess
import sys
import unittest

SOURCE, CAMPAIGN_CLI, WORK = sys.argv[1:4]
sys.path.insert(0, os.path.join(SOURCE, "scripts", "report"))
import make_report  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

FIXTURES = os.path.join(SOURCE, "tests", "integration", "report", "fixtures")


class AxisChecks(unittest.TestCase):
    def plot(self, xlabel, ylabel):
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        return fig

    def test_labels_with_units_pass(self):
        make_report.check_axes(self.plot("altitude [m]", "probability [fraction]"), "ok.png")

    def test_a_missing_label_is_refused(self):
        with self.assertRaisesRegex(make_report.ReportError, "bad.png: the y axis has no label"):
            make_report.check_axes(self.plot("altitude [m]", ""), "bad.png")

    def test_a_label_without_unit_is_refused(self):
        with self.assertRaisesRegex(make_report.ReportError, "x axis label 'altitude' has no"):
            make_report.check_axes(self.plot("altitude", "p [fraction]"), "bad.png")


class Loading(unittest.TestCase):
    def write(self, name, text):
        path = os.path.join(WORK, name)
        with open(path, "w") as f:
            f.write(text)
        return path

    def test_a_row_without_metric_is_refused_with_its_line(self):
        path = self.write("bad.jsonl", '{"bench": "b", "case": "c", "metric": "m", "value": 1}\n'
                                       '{"bench": "b", "case": "c", "value": 1}\n')
        with self.assertRaisesRegex(make_report.ReportError, "bad.jsonl:2: a row needs"):
            make_report.load_bench([path])

    def test_a_line_that_is_not_json_is_refused(self):
        path = self.write("notjson.jsonl", '{"bench": "b", "case": \n')
        with self.assertRaisesRegex(make_report.ReportError, "notjson.jsonl:1: not JSON"):
            make_report.load_bench([path])

    def test_the_last_file_of_a_bench_wins(self):
        a = self.write("a.jsonl", '{"bench": "b", "case": "c", "metric": "m", "value": 1}\n')
        b = self.write("b.jsonl", '{"bench": "b", "case": "c", "metric": "m", "value": 2}\n')
        rows, sources = make_report.load_bench([a, b])
        self.assertEqual(rows["b"][0]["value"], 2)
        self.assertEqual(sources["b"], b)


class Fig11Trend(unittest.TestCase):
    @staticmethod
    def point(x, det, safe, found, held, trials):
        # As the scan campaign counts them: selection over the scans that chose a site.
        return (x, {"mean": det}, {"p": safe / found, "successes": safe, "n": found},
                {"proportions": {"any_truly_safe": {"successes": held, "n": trials},
                                 "site_found": {"successes": found, "n": trials}},
                 "values": {"marked_safe_sites": {"mean": 400.0},
                            "false_safe_sites": {"mean": x / 100.0}}})

    def test_ends_peak_and_worst_point_are_read_from_the_sweep(self):
        vp = [self.point(100.0, 0.25, 92, 93, 100, 100),
              self.point(500.0, 0.70, 100, 100, 100, 100),
              self.point(1000.0, 0.60, 99, 100, 100, 100)]
        text = make_report.fig11_trend(vp, "m")
        self.assertIn("P(detect safe) 0.25 at 100 m, peak 0.7 at 500 m, 0.6 at 1000 m", text)
        self.assertIn("lowest 0.989 (92 / 93) at 100 m", text)
        self.assertIn("truly hazardous 0.0025 at 100 m, 0.025 at 1000 m", text)
        self.assertIn("in view in 100 / 100 scans and a site was chosen in 93 / 100", text)


class Table2Series(unittest.TestCase):
    @staticmethod
    def campaign(variant, points):
        return {"base": {"fsw": {"hazard_variant": variant}},
                "points": [{"params": {"scene.rock_density": k},
                            "proportions": {"truly_safe": {"successes": ok, "n": n, "p": ok / n}}}
                           for k, ok, n in points]}

    def test_the_point_with_more_landings_stands_for_a_shared_point(self):
        table2 = self.campaign("per_cell_robust", [(0.3, 993, 1000), (0.2, 998, 1000)])
        variants = self.campaign("per_cell_robust", [(0.2, 100, 100), (0.3, 99, 100),
                                                     (0.05, 100, 100)])
        for order in ([table2, variants], [variants, table2]):
            series = make_report.table2_series(order)
            self.assertEqual([(k, s["n"]) for k, s in series["per_cell_robust"]],
                             [(0.05, 100), (0.2, 1000), (0.3, 1000)])


class WholeReport(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.summary = os.path.join(WORK, "table2.summary.json")
        subprocess.run([CAMPAIGN_CLI, "summary", os.path.join(FIXTURES, "table2_excerpt.jsonl"),
                        "--json", cls.summary], check=True, stdout=subprocess.DEVNULL)
        cls.out = os.path.join(WORK, "report")
        status = make_report.main(["--out", cls.out, "--bench",
                                   os.path.join(FIXTURES, "bench_excerpt.jsonl"),
                                   "--campaign", cls.summary])
        assert status == 0, status
        with open(os.path.join(cls.out, "index.html")) as f:
            cls.page = f.read()

    def test_table2_carries_the_summary_numbers(self):
        with open(self.summary) as f:
            point = json.load(f)["points"][0]
        safe = point["proportions"]["truly_safe"]
        # The fixture: six real landings at k = 0.20, one of them on a hazard.
        self.assertEqual((safe["successes"], safe["n"]), (5, 6))
        self.assertIn("5 / 6", self.page)
        self.assertIn(make_report.interval(*safe["wilson95"]), self.page)
        self.assertIn(make_report.interval(*safe["clopper_pearson95"]), self.page)
        self.assertIn("0.93", self.page)  # the paper's value, from the definition's reference

    def test_every_plot_is_written_and_named_in_the_page(self):
        with open(os.path.join(self.out, "figures.json")) as f:
            figures = json.load(f)
        names = {f["file"] for f in figures}
        self.assertTrue({"table2.png", "lidar_trace.png", "lidar_speed_vs_error.png",
                         "guidance_fuel.png"} <= names, names)
        for f in figures:
            self.assertTrue(os.path.getsize(os.path.join(self.out, f["file"])) > 1000)
            self.assertIn(f'src="{f["file"]}"', self.page)
            for xlabel, ylabel in f["axes"]:
                self.assertRegex(xlabel, r"\[.+\]")
                self.assertRegex(ylabel, r"\[.+\]")

    def test_what_is_missing_is_said(self):
        self.assertIn("Fig. 11", self.page)
        self.assertIn("no scan campaign was given", self.page)


if __name__ == "__main__":
    os.makedirs(WORK, exist_ok=True)
    unittest.main(argv=[sys.argv[0], "-v"])

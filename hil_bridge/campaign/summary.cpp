#include "hil_bridge/campaign/summary.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <sstream>
#include <string_view>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

// The exit reason without the run-specific detail after the first ':' of an error.
std::string exit_class(const std::string& exit) {
  if (exit.rfind("error: ", 0) == 0) {
    const std::size_t colon = exit.find(':', 7);
    return exit.substr(
        0, colon == std::string::npos ? std::min<std::size_t>(exit.size(), 60) : colon);  // NOLINT
  }
  return exit;
}

ProportionStats proportion(std::uint64_t k, std::uint64_t n) {
  ProportionStats s;
  s.successes = k;
  s.n = n;
  s.p = static_cast<double>(k) / static_cast<double>(n);
  s.wilson = wilson_interval(k, n);
  s.clopper_pearson = clopper_pearson_interval(k, n);
  return s;
}

ValueStats value_stats(const std::vector<double>& v) {
  ValueStats s;
  s.n = v.size();
  s.mean = mean(v);
  s.mean_ci = mean_t_interval(v);
  s.p05 = percentile(v, 0.05);
  s.p50 = percentile(v, 0.50);
  s.p95 = percentile(v, 0.95);
  s.min = percentile(v, 0.0);
  s.max = percentile(v, 1.0);
  return s;
}

std::string fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, v);
  return buffer;
}

// Concatenation by append (GCC 12's -Wrestrict misfires on chains of operator+ at -O3).
std::string cat(std::initializer_list<std::string_view> parts) {
  std::string out;
  for (const std::string_view p : parts) out.append(p);
  return out;
}

std::string interval_text(const Interval& i, int decimals) {
  return cat({"[", fixed(i.lo, decimals), ", ", fixed(i.hi, decimals), "]"});
}

std::string pad(const std::string& s, std::size_t width, bool right = true) {
  if (s.size() >= width) return s;
  std::string out;
  out.reserve(width);
  if (!right) out.append(s);
  out.append(width - s.size(), ' ');
  if (right) out.append(s);
  return out;
}

json interval_json(const Interval& i) { return json::array({i.lo, i.hi}); }

}  // namespace

CampaignSummary summarize(const ResultsContent& results) {
  CampaignSummary s;
  const json& header = results.header;
  const json definition =
      header.is_object() ? header.value("definition", json::object()) : json::object();
  s.name = definition.value("name", "");
  s.kind = definition.value("kind", "");
  s.runs_per_point = definition.value("runs_per_point", std::uint64_t{0});
  s.base = definition.value("base", json::object());
  s.definition_hash = header.is_object() ? header.value("definition_hash", "") : "";
  s.git_commit = header.is_object() ? header.value("git_commit", "") : "";
  std::vector<Reference> references;
  for (const json& r : definition.value("reference", json::array())) {
    references.push_back({r.value("point", json::object()), r.value("outcome", ""),
                          r.value("value", 0.0), r.value("source", "")});
  }

  std::map<std::size_t, std::vector<const json*>> by_point;
  for (const auto& [key, line] : results.runs) by_point[key.first].push_back(&line);
  std::vector<double> all_wall_s;
  for (const auto& [point, lines] : by_point) {
    PointSummary ps;
    ps.point = point;
    ps.params = lines.front()->value("params", json::object());
    CampaignPoint cp;
    cp.index = point;
    for (auto it = ps.params.begin(); it != ps.params.end(); ++it) {
      cp.values.push_back({it.key(), *it});
    }
    ps.label = cp.label().empty() ? "(base)" : cp.label();
    for (const Reference& r : references) {
      if (point_matches(cp, r.point)) ps.references.push_back(r);
    }
    std::map<std::string, std::uint64_t> true_counts;
    std::map<std::string, std::uint64_t> bool_counts;
    std::map<std::string, std::vector<double>> numbers;
    for (const json* line : lines) {
      ++ps.runs;
      if (is_error_run(*line)) ++ps.errors;
      const json& o = line->value("outcome", json::object());
      ++ps.exits[exit_class(o.value("exit", "?"))];
      for (auto it = o.begin(); it != o.end(); ++it) {
        if (it->is_boolean()) {
          ++bool_counts[it.key()];
          if (it->get<bool>()) ++true_counts[it.key()];
        } else if (it->is_number()) {
          numbers[it.key()].push_back(it->get<double>());
        }
      }
      const double wall_s = line->value("wall_s", 0.0);
      numbers["wall_s"].push_back(wall_s);
      all_wall_s.push_back(wall_s);
    }
    // A proportion is over the runs that carry the flag: a landing that ended in an error
    // carries truly_safe = false (it did not land safely); a scan without a site carries no
    // selected_truly_safe (the paper counts selection over scans with a site).
    for (const auto& [name, count] : bool_counts) {
      ps.proportions[name] = proportion(true_counts[name], count);
    }
    for (const auto& [name, v] : numbers) {
      ValueStats& vs = ps.values[name] = value_stats(v);
      if (name == "safe_site_detection") {  // a fraction: its mean's t interval cut to [0, 1]
        vs.mean_ci.lo = std::max(vs.mean_ci.lo, 0.0);
        vs.mean_ci.hi = std::min(vs.mean_ci.hi, 1.0);
      }
    }
    s.points.push_back(std::move(ps));
  }
  s.serial_wall_per_1000_s = all_wall_s.empty() ? 0.0 : 1000.0 * mean(all_wall_s);

  std::map<std::pair<std::string, int>, ThroughputStats> throughput;
  for (const json& session : results.sessions) {
    const std::uint64_t runs = session.value("runs", std::uint64_t{0});
    if (runs == 0) continue;
    const std::string runner = session.value("runner", "?");
    const int jobs = session.value("jobs", 0);
    ThroughputStats& t = throughput[{runner, jobs}];
    t.runner = runner;
    t.jobs = jobs;
    t.runs += runs;
    t.wall_s += session.value("wall_s", 0.0);
  }
  for (auto& [key, t] : throughput) {
    (void)key;
    t.wall_per_1000_s = 1000.0 * t.wall_s / static_cast<double>(t.runs);
    s.throughput.push_back(t);
  }
  return s;
}

std::string summary_table(const CampaignSummary& s) {
  std::ostringstream out;
  out << "campaign " << s.name << " (" << s.kind << ", definition " << s.definition_hash << ", "
      << s.git_commit << ")\n";
  std::size_t label_width = 5;
  for (const PointSummary& p : s.points) label_width = std::max(label_width, p.label.size());
  const bool landing = s.kind == "landing";
  const std::string primary = landing ? "truly_safe" : "selected_truly_safe";
  out << pad("point", label_width, false) << pad("N", 7)
      << pad(landing ? "safe/n" : "sel.safe/n", 11) << pad("p", 7) << pad("Wilson 95%", 17)
      << pad("Clopper-Pearson", 17) << pad("ref", 6);
  if (landing) {
    out << pad("landed", 7) << pad("err", 5) << pad("miss p50/p95 m", 16) << pad("hazard p5 m", 12)
        << pad("redes.", 7) << pad("fuel kg", 8);
  } else {
    out << pad("detect mean [95% t]", 26) << pad("found", 7) << pad("err", 5) << pad("cpu ms", 8);
  }
  out << pad("run s", 7) << "\n";
  for (const PointSummary& p : s.points) {
    out << pad(p.label, label_width, false) << pad(std::to_string(p.runs), 7);
    const auto it = p.proportions.find(primary);
    if (it != p.proportions.end()) {
      out << pad(cat({std::to_string(it->second.successes), "/", std::to_string(it->second.n)}), 11)
          << pad(fixed(it->second.p, 3), 7) << pad(interval_text(it->second.wilson, 3), 17)
          << pad(interval_text(it->second.clopper_pearson, 3), 17);
    } else {
      out << pad("-", 11) << pad("-", 7) << pad("-", 17) << pad("-", 17);
    }
    std::string ref = "-";
    for (const Reference& r : p.references) {
      if (r.outcome == primary) ref = fixed(r.value, 2);
    }
    out << pad(ref, 6);
    auto value = [&](const std::string& name) -> const ValueStats* {
      const auto v = p.values.find(name);
      return v == p.values.end() ? nullptr : &v->second;
    };
    if (landing) {
      const auto landed = p.proportions.find("landed");
      out << pad(landed == p.proportions.end() ? "0" : std::to_string(landed->second.successes), 7)
          << pad(std::to_string(p.errors), 5);
      const ValueStats* miss = value("miss_distance_m");
      out << pad(miss ? cat({fixed(miss->p50, 2), "/", fixed(miss->p95, 2)}) : "-", 16);
      const ValueStats* hazard = value("nearest_hazard_m");
      out << pad(hazard ? fixed(hazard->p05, 2) : "-", 12);
      const ValueStats* redes = value("redesignations");
      out << pad(redes ? fixed(redes->mean, 2) : "-", 7);
      const ValueStats* fuel = value("propellant_kg");
      out << pad(fuel ? fixed(fuel->mean, 1) : "-", 8);
    } else {
      const ValueStats* det = value("safe_site_detection");
      out << pad(det ? cat({fixed(det->mean, 3), " ", interval_text(det->mean_ci, 3)}) : "-", 26);
      const auto found = p.proportions.find("site_found");
      out << pad(found == p.proportions.end() ? "-" : fixed(found->second.p, 3), 7)
          << pad(std::to_string(p.errors), 5);
      const ValueStats* ms = value("detection_cpu_ms");  // CPU: wall time suffers the load
      out << pad(ms ? fixed(ms->mean, 2) : "-", 8);
    }
    const ValueStats* wall = value("wall_s");
    out << pad(wall ? fixed(wall->mean, 2) : "-", 7) << "\n";
  }
  for (const PointSummary& p : s.points) {
    for (const auto& [exit, count] : p.exits) {
      if (exit == "touchdown" || exit == "ok") continue;
      out << "  " << p.label << ": " << count << " x " << exit << "\n";
    }
  }
  for (const PointSummary& p : s.points) {
    for (const Reference& r : p.references) {
      out << "  ref " << p.label << " " << r.outcome << " = " << fixed(r.value, 3) << ": "
          << r.source << "\n";
    }
  }
  out << "wall time per 1000 runs: serial (mean run x 1000) " << fixed(s.serial_wall_per_1000_s, 0)
      << " s";
  for (const ThroughputStats& t : s.throughput) {
    out << "; " << t.runner << " x" << t.jobs << " " << fixed(t.wall_per_1000_s, 0) << " s ("
        << t.runs << " runs)";
  }
  out << "\n";
  return out.str();
}

json to_json(const CampaignSummary& s) {
  json j = {{"name", s.name},
            {"kind", s.kind},
            {"definition_hash", s.definition_hash},
            {"git_commit", s.git_commit},
            {"runs_per_point", s.runs_per_point},
            {"base", s.base},
            {"serial_wall_per_1000_s", s.serial_wall_per_1000_s}};
  json points = json::array();
  for (const PointSummary& p : s.points) {
    json pj = {{"point", p.point}, {"label", p.label},   {"params", p.params},
               {"runs", p.runs},   {"errors", p.errors}, {"exits", p.exits}};
    json props = json::object();
    for (const auto& [name, st] : p.proportions) {
      props[name] = {{"successes", st.successes},
                     {"n", st.n},
                     {"p", st.p},
                     {"wilson95", interval_json(st.wilson)},
                     {"clopper_pearson95", interval_json(st.clopper_pearson)}};
    }
    pj["proportions"] = props;
    json values = json::object();
    for (const auto& [name, st] : p.values) {
      values[name] = {{"n", st.n},     {"mean", st.mean}, {"mean_t95", interval_json(st.mean_ci)},
                      {"p05", st.p05}, {"p50", st.p50},   {"p95", st.p95},
                      {"min", st.min}, {"max", st.max}};
    }
    pj["values"] = values;
    json refs = json::array();
    for (const Reference& r : p.references) {
      refs.push_back({{"outcome", r.outcome}, {"value", r.value}, {"source", r.source}});
    }
    pj["reference"] = refs;
    points.push_back(pj);
  }
  j["points"] = points;
  json throughput = json::array();
  for (const ThroughputStats& t : s.throughput) {
    throughput.push_back({{"runner", t.runner},
                          {"jobs", t.jobs},
                          {"runs", t.runs},
                          {"wall_s", t.wall_s},
                          {"wall_per_1000_s", t.wall_per_1000_s}});
  }
  j["throughput"] = throughput;
  return j;
}

}  // namespace lidar_hil::campaign

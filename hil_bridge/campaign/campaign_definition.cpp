#include "hil_bridge/campaign/campaign_definition.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

#include "hil_bridge/campaign/scan_kind.hpp"

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& field, const std::string& why) {
  throw std::invalid_argument("campaign: " + field + " " + why);
}

const std::vector<std::string> kTopLevelFields = {
    "name", "description", "kind",  "runs_per_point", "base_seed", "common_random_numbers",
    "base", "grid",        "grids", "reference"};

// Merges `patch` into `target` object by object (values replace values).
void merge_into(json& target, const json& patch) {
  for (auto it = patch.begin(); it != patch.end(); ++it) {
    if (it->is_object() && target.contains(it.key()) && target[it.key()].is_object()) {
      merge_into(target[it.key()], *it);
    } else {
      target[it.key()] = *it;
    }
  }
}

// The run kind's configuration of `config_json`, validated; throws naming the field.
void check_config(RunKind kind, const json& config_json) {
  if (kind == RunKind::landing) {
    bridge::LandingConfig c;
    bridge::apply_json(config_json, c);
    bridge::validate(c);
  } else {
    (void)scan_config_from_json(config_json);  // throws naming the field
  }
}

std::uint64_t read_unsigned(const json& root, const std::string& field, std::uint64_t lo,
                            std::uint64_t hi, std::uint64_t fallback) {
  if (!root.contains(field)) return fallback;
  const json& j = root[field];
  if (!j.is_number_unsigned() && !(j.is_number_integer() && j.get<std::int64_t>() >= 0)) {
    fail(field, "must be a non-negative integer, got " + j.dump());
  }
  const auto v = j.get<std::uint64_t>();
  if (v < lo || v > hi) {
    fail(field,
         "= " + j.dump() + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return v;
}

std::vector<std::pair<std::string, std::vector<json>>> read_grid(const json& grid,
                                                                 const std::string& where) {
  if (!grid.is_object()) fail(where, "must be an object of field -> list of values");
  std::vector<std::pair<std::string, std::vector<json>>> out;
  for (auto it = grid.begin(); it != grid.end(); ++it) {
    const std::string field = where + "." + it.key();
    if (!it->is_array() || it->empty()) fail(field, "must be a non-empty list of values");
    std::vector<json> values;
    for (const json& v : *it) {
      if (v.is_object() || v.is_array() || v.is_null()) {
        fail(field, "values must be numbers, booleans or strings, got " + v.dump());
      }
      values.push_back(v);
    }
    out.emplace_back(it.key(), std::move(values));
  }
  if (out.empty()) fail(where, "must name at least one field");
  return out;
}

std::string value_text(const json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.6g", v.get<double>());
    return buffer;
  }
  return v.dump();
}

bool values_equal(const json& a, const json& b) {
  if (a.is_number() && b.is_number()) {
    return std::abs(a.get<double>() - b.get<double>()) <=
           1e-12 * std::max(1.0, std::abs(a.get<double>()));
  }
  return a == b;
}

}  // namespace

std::string to_string(RunKind kind) { return kind == RunKind::landing ? "landing" : "scan"; }

std::string CampaignPoint::label() const {
  std::string s;
  for (const Assignment& a : values) {
    if (!s.empty()) s += " ";
    s += a.field + "=" + value_text(a.value);
  }
  return s;
}

json CampaignPoint::params() const {
  json j = json::object();
  for (const Assignment& a : values) j[a.field] = a.value;
  return j;
}

void CampaignDefinition::expand() {
  points_.clear();
  for (std::size_t g = 0; g < grids.size(); ++g) {
    const auto& grid = grids[g];
    std::vector<std::size_t> at(grid.size(), 0);
    while (true) {
      CampaignPoint p;
      p.index = points_.size();
      p.grid = g;
      for (std::size_t f = 0; f < grid.size(); ++f) {
        p.values.push_back({grid[f].first, grid[f].second[at[f]]});
      }
      points_.push_back(std::move(p));
      // Odometer, last field fastest.
      std::size_t f = grid.size();
      while (f > 0) {
        --f;
        if (++at[f] < grid[f].second.size()) break;
        at[f] = 0;
        if (f == 0) {
          f = grid.size() + 1;
          break;
        }
      }
      if (f == grid.size() + 1 || grid.empty()) break;
    }
  }
}

json nested(const std::string& dotted, const json& value) {
  json root = json::object();
  json* node = &root;
  std::size_t start = 0;
  for (std::size_t dot = dotted.find('.'); dot != std::string::npos;
       start = dot + 1, dot = dotted.find('.', start)) {
    node = &(*node)[dotted.substr(start, dot - start)];
  }
  (*node)[dotted.substr(start)] = value;
  return root;
}

CampaignDefinition parse_definition(const json& root) {
  if (!root.is_object()) fail("(top level)", "must be a JSON object");
  for (auto it = root.begin(); it != root.end(); ++it) {
    bool known = false;
    for (const std::string& f : kTopLevelFields) known = known || f == it.key();
    if (!known) {
      fail(it.key(),
           "is not a campaign field (name, description, kind, runs_per_point, "
           "base_seed, common_random_numbers, base, grid, grids, reference)");
    }
  }
  CampaignDefinition d;
  if (root.contains("name")) {
    if (!root["name"].is_string() || root["name"].get<std::string>().empty()) {
      fail("name", "must be a non-empty string");
    }
    d.name = root["name"].get<std::string>();
  }
  if (root.contains("description")) {
    if (!root["description"].is_string()) fail("description", "must be a string");
    d.description = root["description"].get<std::string>();
  }
  if (!root.contains("kind")) fail("kind", "is missing (landing or scan)");
  if (root["kind"] == "landing") {
    d.kind = RunKind::landing;
  } else if (root["kind"] == "scan") {
    d.kind = RunKind::scan;
  } else {
    fail("kind", "= " + root["kind"].dump() + " is not one of landing, scan");
  }
  if (!root.contains("runs_per_point")) fail("runs_per_point", "is missing");
  d.runs_per_point = read_unsigned(root, "runs_per_point", 1, 10'000'000, 1);
  d.base_seed = read_unsigned(root, "base_seed", 0, UINT64_MAX, 1);
  if (root.contains("common_random_numbers")) {
    if (!root["common_random_numbers"].is_boolean()) {
      fail("common_random_numbers", "must be true or false");
    }
    d.common_random_numbers = root["common_random_numbers"].get<bool>();
  }
  if (root.contains("base")) {
    if (!root["base"].is_object()) fail("base", "must be an object of configuration fields");
    d.base = root["base"];
  }
  try {
    check_config(d.kind, d.base);
  } catch (const std::invalid_argument& e) {
    fail("base", std::string("is invalid: ") + e.what());
  }
  if (root.contains("grid") && root.contains("grids")) fail("grids", "and grid: give one of them");
  if (root.contains("grid")) {
    d.grids.push_back(read_grid(root["grid"], "grid"));
  } else if (root.contains("grids")) {
    if (!root["grids"].is_array() || root["grids"].empty()) {
      fail("grids", "must be a non-empty list of grids");
    }
    for (std::size_t g = 0; g < root["grids"].size(); ++g) {
      d.grids.push_back(read_grid(root["grids"][g], "grids[" + std::to_string(g) + "]"));
    }
  } else {
    fail("grid", "is missing (field -> list of values; the base alone: {\"scene.seed\": [1]})");
  }
  // Every value at every point, each checked on its own so the error names it.
  for (std::size_t g = 0; g < d.grids.size(); ++g) {
    const std::string where = root.contains("grid") ? "grid" : "grids[" + std::to_string(g) + "]";
    for (const auto& [field, values] : d.grids[g]) {
      for (std::size_t i = 0; i < values.size(); ++i) {
        json config = d.base;
        merge_into(config, nested(field, values[i]));
        try {
          check_config(d.kind, config);
        } catch (const std::invalid_argument& e) {
          fail(where + "." + field + "[" + std::to_string(i) + "]",
               "= " + values[i].dump() + ": " + e.what());
        }
      }
    }
  }
  if (root.contains("reference")) {
    const json& refs = root["reference"];
    if (!refs.is_array()) fail("reference", "must be a list");
    for (std::size_t i = 0; i < refs.size(); ++i) {
      const std::string where = "reference[" + std::to_string(i) + "]";
      const json& r = refs[i];
      if (!r.is_object() || !r.contains("point") || !r["point"].is_object() ||
          !r.contains("outcome") || !r["outcome"].is_string() || !r.contains("value") ||
          !r["value"].is_number()) {
        fail(where,
             "must be {\"point\": {...}, \"outcome\": \"...\", \"value\": number, "
             "\"source\": \"...\"}");
      }
      Reference ref;
      ref.point = r["point"];
      ref.outcome = r["outcome"].get<std::string>();
      ref.value = r["value"].get<double>();
      if (r.contains("source") && r["source"].is_string()) ref.source = r["source"];
      d.references.push_back(std::move(ref));
    }
  }
  d.expand();
  return d;
}

CampaignDefinition load_definition(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("campaign: cannot open '" + path.string() + "'");
  json j;
  try {
    in >> j;
  } catch (const json::parse_error& e) {
    throw std::invalid_argument("campaign: '" + path.string() + "' is not JSON: " + e.what());
  }
  CampaignDefinition d = parse_definition(j);
  if (d.name.empty()) d.name = path.stem().string();
  return d;
}

json canonical_json(const CampaignDefinition& d) {
  json j = json::object();
  j["kind"] = to_string(d.kind);
  j["base_seed"] = d.base_seed;
  j["common_random_numbers"] = d.common_random_numbers;
  j["base"] = d.base;
  json grids = json::array();
  for (const auto& grid : d.grids) {
    json g = json::object();
    for (const auto& [field, values] : grid) g[field] = values;
    grids.push_back(g);
  }
  j["grids"] = grids;
  return j;
}

std::string definition_hash(const CampaignDefinition& d) {
  const std::string text = canonical_json(d).dump();
  std::uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a 64 offset basis
  for (const char ch : text) {
    h ^= static_cast<std::uint8_t>(ch);
    h *= 0x100000001b3ULL;  // FNV prime
  }
  char buffer[17];
  std::snprintf(buffer, sizeof buffer, "%016llx", static_cast<unsigned long long>(h));
  return buffer;
}

json to_json(const CampaignDefinition& d) {
  json j = canonical_json(d);
  j["name"] = d.name;
  j["description"] = d.description;
  j["runs_per_point"] = d.runs_per_point;
  json refs = json::array();
  for (const Reference& r : d.references) {
    refs.push_back(
        {{"point", r.point}, {"outcome", r.outcome}, {"value", r.value}, {"source", r.source}});
  }
  j["reference"] = refs;
  return j;
}

std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

std::uint64_t run_seed(const CampaignDefinition& d, std::size_t point, std::uint64_t run) {
  const std::uint64_t p = d.common_random_numbers ? 0 : static_cast<std::uint64_t>(point) + 1;
  return mix64(mix64(mix64(d.base_seed) ^ p) ^ run);
}

bridge::LandingConfig landing_config_for(const CampaignDefinition& d, const CampaignPoint& point,
                                         std::uint64_t seed) {
  json config = d.base;
  for (const Assignment& a : point.values) merge_into(config, nested(a.field, a.value));
  bridge::LandingConfig c;
  bridge::apply_json(config, c);
  // Seeds in the landing config's allowed range [0, 1.8e19].
  c.scene.seed = seed % 18'000'000'000'000'000'000ULL;
  c.faults.seed = mix64(seed) % 18'000'000'000'000'000'000ULL;
  c.images = false;
  c.progress = false;
  bridge::validate(c);
  return c;
}

json point_config_json(const CampaignDefinition& d, const CampaignPoint& point) {
  json config = d.base;
  for (const Assignment& a : point.values) merge_into(config, nested(a.field, a.value));
  return config;
}

bool point_matches(const CampaignPoint& point, const json& selector) {
  for (auto it = selector.begin(); it != selector.end(); ++it) {
    bool found = false;
    for (const Assignment& a : point.values) {
      if (a.field == it.key() && values_equal(a.value, *it)) found = true;
    }
    if (!found) return false;
  }
  return true;
}

}  // namespace lidar_hil::campaign

#pragma once
// The campaign results file: JSON lines, appended and flushed one run at a time so that a
// campaign killed at any moment keeps every run it finished (format "lidar-hil-campaign/1"):
//
//   {"type":"header","format":..,"definition_hash":..,"definition":{..},"git_commit":..,
//    "machine":{..},"created_utc":..}                         first line, once
//   {"type":"run","point":3,"run":17,"seed":..,"params":{..},"wall_s":..,"outcome":{..}}
//   {"type":"session","runner":"fork","jobs":2,"runs":..,"wall_s":..,..}   one per invocation
//
// A run is keyed by (point, run); if a key appears twice (a retried error), the last line wins.
// Reading tolerates a torn last line (the process was killed mid-write): it is reported and,
// when resuming, cut off before anything is appended.

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "hil_bridge/campaign/campaign_definition.hpp"

namespace lidar_hil::campaign {

inline constexpr const char* kResultsFormat = "lidar-hil-campaign/1";

using RunKey = std::pair<std::size_t, std::uint64_t>;  // (point, run)

struct ResultsContent {
  nlohmann::json header;                  // null if the file had none
  std::map<RunKey, nlohmann::json> runs;  // the last line of each key
  std::vector<nlohmann::json> sessions;
  std::uintmax_t good_bytes = 0;  // bytes up to the end of the last whole line
  bool torn_tail = false;         // bytes after it that are not a whole line
};

// Reads a results file; throws std::runtime_error naming the file and line of a bad line
// (other than a torn last one).
[[nodiscard]] ResultsContent read_results(const std::filesystem::path& path);

// True if a run line's outcome reports an error (exit other than a normal end).
[[nodiscard]] bool is_error_run(const nlohmann::json& run_line);

// The header line for a definition: hash, definition, git commit, machine, time.
[[nodiscard]] nlohmann::json make_header(const CampaignDefinition& definition);
[[nodiscard]] nlohmann::json machine_json();
// The commit the binary was built from ("<sha>", "<sha>-dirty"), with the source tree's commit
// beside it when the tree has moved on since the build; $LIDAR_HIL_GIT_COMMIT when set (a build
// from an exported tree, a deployment).
[[nodiscard]] std::string git_commit();
// git_commit()'s rule: `built` when the tree is still at it (or unknown), else
// "<built> (source tree now <tree_now>)"; the tree's commit when the build's is unknown.
[[nodiscard]] std::string describe_commit(const std::string& built, const std::string& tree_now);
[[nodiscard]] std::string utc_now();  // ISO 8601

// Appends whole lines, each flushed to the kernel as one write.
class ResultsWriter {
 public:
  explicit ResultsWriter(const std::filesystem::path& path);
  ~ResultsWriter();
  ResultsWriter(const ResultsWriter&) = delete;
  ResultsWriter& operator=(const ResultsWriter&) = delete;
  void write(const nlohmann::json& line);
  void write_raw_line(const std::string& line);  // `line` without its '\n'

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

// Prepares `path` for a campaign: a new file gets the header; an existing one is refused unless
// `resume`, and then only if its header has the same definition hash (std::runtime_error with
// both hashes and names otherwise); a torn last line is cut off. Returns what the file holds.
[[nodiscard]] ResultsContent open_results(const std::filesystem::path& path,
                                          const CampaignDefinition& definition, bool resume);

// The shard files of `path` left by the MPI runner ("<path>.shard-<rank>"), in rank order.
[[nodiscard]] std::vector<std::filesystem::path> shard_files(const std::filesystem::path& path);
[[nodiscard]] std::filesystem::path shard_file(const std::filesystem::path& path, int rank);

// Merges the shards into `path` (which must exist with a header): every run of the file and the
// shards once (a shard's line wins over the file's), sorted by (point, run), then the file's
// session lines and `sessions`; written to a temporary file and renamed over `path`, then the
// shards are removed. A shard of another definition is refused (std::runtime_error). Returns
// the merged content.
ResultsContent merge_shards(const std::filesystem::path& path,
                            const std::vector<std::filesystem::path>& shards,
                            const std::vector<nlohmann::json>& sessions = {});

}  // namespace lidar_hil::campaign

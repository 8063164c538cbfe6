#include "hil_bridge/campaign/results_file.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <fstream>
#include <stdexcept>
#include <thread>
#include <unistd.h>

#include <sys/utsname.h>

#include "hil_bridge/campaign/build_commit.hpp"  // generated at build time

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

std::string run_command(const std::string& command) {
  std::string out;
  if (FILE* p = ::popen(command.c_str(), "r")) {
    char buffer[256];
    while (std::fgets(buffer, sizeof buffer, p) != nullptr) out += buffer;
    ::pclose(p);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  return out;
}

}  // namespace

ResultsContent read_results(const std::filesystem::path& path) {
  ResultsContent content;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("campaign results: cannot open '" + path.string() + "'");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::size_t start = 0;
  std::size_t line_number = 0;
  while (start < text.size()) {
    const std::size_t end = text.find('\n', start);
    ++line_number;
    if (end == std::string::npos) {
      content.torn_tail = true;  // no newline: the writer was killed mid-line
      break;
    }
    const std::string line = text.substr(start, end - start);
    json j;
    try {
      j = json::parse(line);
    } catch (const json::parse_error& e) {
      throw std::runtime_error("campaign results: " + path.string() + ":" +
                               std::to_string(line_number) + " is not JSON: " + e.what());
    }
    const std::string type = j.value("type", "");
    if (type == "header") {
      if (!content.header.is_null()) {
        throw std::runtime_error("campaign results: " + path.string() + ":" +
                                 std::to_string(line_number) + " is a second header");
      }
      content.header = j;
    } else if (type == "run") {
      if (!j.contains("point") || !j.contains("run") || !j["point"].is_number_unsigned() ||
          !j["run"].is_number_unsigned()) {
        throw std::runtime_error("campaign results: " + path.string() + ":" +
                                 std::to_string(line_number) + " is a run without point/run");
      }
      content.runs[{j["point"].get<std::size_t>(), j["run"].get<std::uint64_t>()}] = j;
    } else if (type == "session") {
      content.sessions.push_back(j);
    } else {
      throw std::runtime_error("campaign results: " + path.string() + ":" +
                               std::to_string(line_number) + " has unknown type '" + type + "'");
    }
    start = end + 1;
    content.good_bytes = start;
  }
  return content;
}

bool is_error_run(const json& run_line) {
  const json& o = run_line.value("outcome", json::object());
  const std::string exit = o.value("exit", "");
  return exit != "touchdown" && exit != "ok";
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  ::gmtime_r(&t, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

std::string describe_commit(const std::string& built, const std::string& tree_now) {
  const auto known = [](const std::string& c) { return !c.empty() && c != "unknown"; };
  if (!known(built)) return known(tree_now) ? tree_now : "unknown";
  if (!known(tree_now) || tree_now == built) return built;
  return built + " (source tree now " + tree_now + ")";
}

std::string git_commit() {
  // A build from an exported tree (git archive, a cluster deployment) has no .git: the
  // deployment says which commit it is.
  if (const char* exported = std::getenv("LIDAR_HIL_GIT_COMMIT");
      exported != nullptr && *exported) {
    return std::string(exported) + " (LIDAR_HIL_GIT_COMMIT)";
  }
  const std::string dir = LIDAR_HIL_SOURCE_DIR;
  std::string tree_now = run_command("git -C '" + dir + "' rev-parse HEAD 2>/dev/null");
  if (!tree_now.empty() &&
      !run_command("git -C '" + dir + "' status --porcelain --untracked-files=no 2>/dev/null")
           .empty()) {
    tree_now += "-dirty";
  }
  return describe_commit(LIDAR_HIL_BUILD_COMMIT, tree_now);
}

json machine_json() {
  json m = json::object();
  utsname u{};
  if (::uname(&u) == 0) {
    m["hostname"] = u.nodename;
    m["kernel"] = std::string(u.sysname) + " " + u.release;
    m["arch"] = u.machine;
  }
  m["cpus"] = std::thread::hardware_concurrency();
  std::ifstream cpu("/proc/cpuinfo");
  for (std::string line; std::getline(cpu, line);) {
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) m["cpu_model"] = line.substr(colon + 2);
      break;
    }
  }
#if defined(__clang__)
  m["compiler"] = "clang " __clang_version__;
#elif defined(__GNUC__)
  m["compiler"] = "gcc " __VERSION__;
#endif
#ifdef NDEBUG
  m["build"] = "release";
#else
  m["build"] = "debug";
#endif
  return m;
}

json make_header(const CampaignDefinition& definition) {
  return {{"type", "header"},
          {"format", kResultsFormat},
          {"definition_hash", definition_hash(definition)},
          {"definition", to_json(definition)},
          {"git_commit", git_commit()},
          {"machine", machine_json()},
          {"created_utc", utc_now()}};
}

ResultsWriter::ResultsWriter(const std::filesystem::path& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    throw std::runtime_error("campaign results: cannot open '" + path.string() +
                             "' for appending: " + std::strerror(errno));
  }
}

ResultsWriter::~ResultsWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void ResultsWriter::write(const json& line) { write_raw_line(line.dump()); }

void ResultsWriter::write_raw_line(const std::string& line) {
  const std::string text = line + "\n";
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd_, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("campaign results: writing '" + path_.string() +
                               "': " + std::strerror(errno));
    }
    done += static_cast<std::size_t>(n);
  }
}

ResultsContent open_results(const std::filesystem::path& path, const CampaignDefinition& definition,
                            bool resume) {
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec) && std::filesystem::file_size(path, ec) > 0;
  if (!exists) {
    if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path(), ec);
    ResultsWriter writer(path);
    const json header = make_header(definition);
    writer.write(header);
    ResultsContent content;
    content.header = header;
    return content;
  }
  if (!resume) {
    throw std::runtime_error("campaign results: '" + path.string() +
                             "' exists; resume it with --resume or write to another --out");
  }
  ResultsContent content = read_results(path);
  const std::string want = definition_hash(definition);
  const std::string have =
      content.header.is_null() ? "(no header)" : content.header.value("definition_hash", "?");
  if (have != want) {
    const std::string have_name =
        content.header.is_null() ? "?" : content.header["definition"].value("name", "?");
    throw std::runtime_error(
        "campaign results: '" + path.string() + "' holds campaign '" + have_name +
        "' with definition hash " + have + ", but '" + definition.name + "' has hash " + want +
        " (base, grid, seeds or kind differ): refusing to resume; write to another --out");
  }
  if (content.torn_tail) {
    std::filesystem::resize_file(path, content.good_bytes);
    content.torn_tail = false;
  }
  return content;
}

std::filesystem::path shard_file(const std::filesystem::path& path, int rank) {
  return path.string() + ".shard-" + std::to_string(rank);
}

std::vector<std::filesystem::path> shard_files(const std::filesystem::path& path) {
  std::vector<std::pair<int, std::filesystem::path>> found;
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  const std::string prefix = path.filename().string() + ".shard-";
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const std::string rank = name.substr(prefix.size());
    if (rank.empty() || rank.find_first_not_of("0123456789") != std::string::npos) continue;
    found.emplace_back(std::stoi(rank), entry.path());
  }
  std::sort(found.begin(), found.end());
  std::vector<std::filesystem::path> out;
  for (auto& [rank, p] : found) out.push_back(std::move(p));
  return out;
}

ResultsContent merge_shards(const std::filesystem::path& path,
                            const std::vector<std::filesystem::path>& shards,
                            const std::vector<json>& sessions) {
  ResultsContent merged = read_results(path);
  if (merged.header.is_null()) {
    throw std::runtime_error("campaign results: '" + path.string() + "' has no header");
  }
  const std::string hash = merged.header.value("definition_hash", "");
  for (const std::filesystem::path& shard : shards) {
    const ResultsContent part = read_results(shard);
    if (!part.header.is_null() && part.header.value("definition_hash", "") != hash) {
      throw std::runtime_error("campaign results: shard '" + shard.string() +
                               "' is of definition " + part.header.value("definition_hash", "?") +
                               ", not " + hash + " of '" + path.string() + "'");
    }
    for (const auto& [key, line] : part.runs) merged.runs[key] = line;
    for (const json& s : part.sessions) merged.sessions.push_back(s);
  }
  for (const json& s : sessions) merged.sessions.push_back(s);
  const std::filesystem::path temporary = path.string() + ".merging";
  {
    std::ofstream out(temporary, std::ios::trunc);
    if (!out)
      throw std::runtime_error("campaign results: cannot write '" + temporary.string() + "'");
    out << merged.header.dump() << "\n";
    for (const auto& [key, line] : merged.runs) out << line.dump() << "\n";
    for (const json& s : merged.sessions) out << s.dump() << "\n";
    out.flush();
    if (!out)
      throw std::runtime_error("campaign results: writing '" + temporary.string() + "' failed");
  }
  std::filesystem::rename(temporary, path);
  for (const std::filesystem::path& shard : shards) std::filesystem::remove(shard);
  merged.good_bytes = std::filesystem::file_size(path);
  merged.torn_tail = false;
  return merged;
}

}  // namespace lidar_hil::campaign

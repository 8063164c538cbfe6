#include "hil_bridge/campaign/runner.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <fcntl.h>
#include <optional>
#include <poll.h>
#include <sched.h>
#include <stdexcept>
#include <unistd.h>

#include <sys/prctl.h>
#include <sys/wait.h>

#include "hil_bridge/campaign/progress.hpp"

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

volatile std::sig_atomic_t g_stop_signal = 0;

void on_stop_signal(int signal) { g_stop_signal = signal; }

// SIGINT/SIGTERM set g_stop_signal, SIGPIPE is ignored (a dead worker's pipe gives EPIPE);
// the previous handlers come back at the end of the scope.
class SignalScope {
 public:
  SignalScope() {
    g_stop_signal = 0;
    struct sigaction stop {};
    stop.sa_handler = on_stop_signal;
    sigemptyset(&stop.sa_mask);
    ::sigaction(SIGINT, &stop, &old_int_);
    ::sigaction(SIGTERM, &stop, &old_term_);
    struct sigaction ignore {};
    ignore.sa_handler = SIG_IGN;
    sigemptyset(&ignore.sa_mask);
    ::sigaction(SIGPIPE, &ignore, &old_pipe_);
  }
  ~SignalScope() {
    ::sigaction(SIGINT, &old_int_, nullptr);
    ::sigaction(SIGTERM, &old_term_, nullptr);
    ::sigaction(SIGPIPE, &old_pipe_, nullptr);
  }
  SignalScope(const SignalScope&) = delete;
  SignalScope& operator=(const SignalScope&) = delete;

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
  struct sigaction old_pipe_ {};
};

bool write_all(int fd, const std::string& text) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    done += static_cast<std::size_t>(n);
  }
  return true;
}

// A worker process's side: run indices in, result lines out, until EOF on its input.
[[noreturn]] void worker_main(int in_fd, int out_fd, const CampaignDefinition& definition,
                              const std::vector<RunSpec>& runs, const RunExecutor& executor) {
  std::string buffer;
  char chunk[256];
  while (true) {
    const std::size_t newline = buffer.find('\n');
    if (newline == std::string::npos) {
      const ssize_t n = ::read(in_fd, chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) ::_exit(0);
      buffer.append(chunk, static_cast<std::size_t>(n));
      continue;
    }
    const std::size_t index = std::stoul(buffer.substr(0, newline));
    buffer.erase(0, newline + 1);
    const json line = execute_run(definition, executor, runs.at(index));
    if (!write_all(out_fd, line.dump() + "\n")) ::_exit(1);
  }
}

struct Worker {
  pid_t pid = -1;
  int to_fd = -1;    // parent writes run indices
  int from_fd = -1;  // parent reads result lines
  std::string buffer;
  std::optional<std::size_t> task;
  Clock::time_point started{};
};

void close_fd(int& fd) {
  if (fd >= 0) ::close(fd);
  fd = -1;
}

bool outcome_flag(const json& line, const std::string& field) {
  const json& o = line.value("outcome", json::object());
  const auto it = o.find(field);
  return it != o.end() && it->is_boolean() && it->get<bool>();
}

// A point is in the selection when there is no --only, or when it matches one of them.
bool point_selected(const CampaignPoint& p, const SelectOptions& select) {
  if (select.only.empty()) return true;
  return std::any_of(select.only.begin(), select.only.end(),
                     [&](const json& s) { return point_matches(p, s); });
}

}  // namespace

std::uint64_t selected_runs(const CampaignDefinition& d, const SelectOptions& select) {
  std::uint64_t n = 0;
  for (const CampaignPoint& p : d.points()) {
    if (point_selected(p, select)) n += d.runs_per_point;
  }
  return n;
}

std::vector<RunSpec> pending_runs(const CampaignDefinition& d, const ResultsContent& done,
                                  const SelectOptions& select) {
  std::vector<std::size_t> points;
  for (const CampaignPoint& p : d.points()) {
    if (point_selected(p, select)) points.push_back(p.index);
  }
  std::vector<RunSpec> out;
  auto add = [&](std::size_t point, std::uint64_t run) {
    const auto it = done.runs.find({point, run});
    if (it != done.runs.end() && !(select.retry_errors && is_error_run(it->second))) return;
    out.push_back({point, run, run_seed(d, point, run)});
  };
  if (select.point_major) {
    for (const std::size_t p : points) {
      for (std::uint64_t r = 0; r < d.runs_per_point; ++r) add(p, r);
    }
  } else {
    for (std::uint64_t r = 0; r < d.runs_per_point; ++r) {
      for (const std::size_t p : points) add(p, r);
    }
  }
  return out;
}

json session_json(const std::string& runner, int jobs, const RunnerReport& report, bool pinned) {
  return {{"type", "session"},
          {"runner", runner},
          {"jobs", jobs},
          {"pinned", pinned},
          {"runs", report.ran},
          {"errors", report.errors},
          {"wall_s", report.wall_s},
          {"interrupted", report.interrupted},
          {"git_commit", git_commit()},
          {"machine", machine_json()},
          {"ended_utc", utc_now()}};
}

RunnerReport run_campaign(const CampaignDefinition& definition, const RunnerOptions& options,
                          const RunExecutor& executor) {
  if (options.jobs < 1) {
    throw std::invalid_argument("campaign: --jobs = " + std::to_string(options.jobs) +
                                " must be at least 1");
  }
  ResultsContent content = open_results(options.out, definition, options.resume);
  const std::vector<RunSpec> runs = pending_runs(definition, content, options.select);
  RunnerReport report;
  report.selected = selected_runs(definition, options.select);
  report.already_done = report.selected - runs.size();

  ProgressState state;
  state.total = report.selected;
  state.done = report.already_done;
  state.done_before = report.already_done;
  for (const auto& [key, line] : content.runs) {
    // Only the runs the selection holds (a file may hold more runs per point than asked for).
    if (key.second >= definition.runs_per_point || key.first >= definition.points().size())
      continue;
    if (options.select.retry_errors && is_error_run(line)) continue;
    if (!point_selected(definition.points()[key.first], options.select)) continue;
    if (outcome_flag(line, options.success_field)) ++state.successes;
    if (is_error_run(line)) ++state.errors;
  }
  state.success_name = options.success_field == "truly_safe" ? "safe" : options.success_field;
  ProgressBar bar(options.progress ? stderr : nullptr, ::isatty(STDERR_FILENO) == 1);

  ResultsWriter writer(options.out);
  SignalScope signals;
  const auto start = Clock::now();
  const pid_t parent = ::getpid();
  std::vector<Worker> workers(static_cast<std::size_t>(std::min<std::uint64_t>(
      static_cast<std::uint64_t>(options.jobs), std::max<std::size_t>(runs.size(), 1))));
  if (runs.empty()) workers.clear();

  // The CPUs this process may run on, for pinning workers.
  std::vector<int> cpus;
  if (options.pin_cpus) {
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    if (::sched_getaffinity(0, sizeof allowed, &allowed) == 0) {
      for (std::size_t c = 0; c < CPU_SETSIZE; ++c) {  // size_t: the macros compare with one
        if (CPU_ISSET(c, &allowed)) cpus.push_back(static_cast<int>(c));
      }
    }
  }
  auto spawn = [&](Worker& w) {
    const auto slot = static_cast<std::size_t>(&w - workers.data());
    int to_child[2];
    int from_child[2];
    if (::pipe2(to_child, O_CLOEXEC) != 0 || ::pipe2(from_child, O_CLOEXEC) != 0) {
      throw std::runtime_error(std::string("campaign: pipe: ") + std::strerror(errno));
    }
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error(std::string("campaign: fork: ") + std::strerror(errno));
    if (pid == 0) {
      // The worker dies with the parent (even on SIGKILL), and leaves Ctrl-C to it.
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (::getppid() != parent) ::_exit(1);
      std::signal(SIGINT, SIG_IGN);
      std::signal(SIGTERM, SIG_DFL);
      std::signal(SIGPIPE, SIG_DFL);
      if (!cpus.empty()) {
        cpu_set_t one;
        CPU_ZERO(&one);
        CPU_SET(static_cast<std::size_t>(cpus[slot % cpus.size()]), &one);
        (void)::sched_setaffinity(0, sizeof one, &one);  // best effort: unpinned still works
      }
      for (Worker& other : workers) {
        close_fd(other.to_fd);
        close_fd(other.from_fd);
      }
      ::close(to_child[1]);
      ::close(from_child[0]);
      worker_main(to_child[0], from_child[1], definition, runs, executor);
    }
    ::close(to_child[0]);
    ::close(from_child[1]);
    w = Worker{};
    w.pid = pid;
    w.to_fd = to_child[1];
    w.from_fd = from_child[0];
  };
  auto reap = [](Worker& w) -> int {
    close_fd(w.to_fd);
    close_fd(w.from_fd);
    int status = 0;
    if (w.pid > 0) ::waitpid(w.pid, &status, 0);
    w.pid = -1;
    return status;
  };
  auto record = [&](const json& line) {
    writer.write(line);
    ++report.ran;
    ++state.done;
    if (is_error_run(line)) {
      ++report.errors;
      ++state.errors;
    }
    if (outcome_flag(line, options.success_field)) ++state.successes;
  };
  auto failed_run = [&](std::size_t index, const std::string& why) {
    const RunSpec& spec = runs[index];
    json outcome = {{"exit", "error: " + why}};
    if (definition.kind == RunKind::landing) {
      outcome["landed"] = false;
      outcome["truly_safe"] = false;
    }
    return json{{"type", "run"},
                {"point", spec.point},
                {"run", spec.run},
                {"seed", spec.seed},
                {"params", definition.points().at(spec.point).params()},
                {"wall_s", 0.0},
                {"outcome", outcome}};
  };

  for (Worker& w : workers) spawn(w);
  std::size_t next = 0;
  auto dispatch = [&](Worker& w) {
    if (next >= runs.size() || g_stop_signal != 0) return;
    if (!write_all(w.to_fd, std::to_string(next) + "\n")) return;  // dead: seen at EOF
    w.task = next++;
    w.started = Clock::now();
  };
  for (Worker& w : workers) dispatch(w);

  auto busy = [&] {
    for (const Worker& w : workers) {
      if (w.task) return true;
    }
    return false;
  };
  while (busy() && g_stop_signal == 0) {
    std::vector<pollfd> fds;
    std::vector<std::size_t> which;
    for (std::size_t i = 0; i < workers.size(); ++i) {
      if (workers[i].task) {
        fds.push_back({workers[i].from_fd, POLLIN, 0});
        which.push_back(i);
      }
    }
    const int ready = ::poll(fds.data(), fds.size(), 200);
    if (ready < 0 && errno != EINTR) {
      throw std::runtime_error(std::string("campaign: poll: ") + std::strerror(errno));
    }
    for (std::size_t k = 0; ready > 0 && k < fds.size(); ++k) {
      if ((fds[k].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
      Worker& w = workers[which[k]];
      char chunk[65536];
      const ssize_t n = ::read(w.from_fd, chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n > 0) {
        w.buffer.append(chunk, static_cast<std::size_t>(n));
        const std::size_t newline = w.buffer.find('\n');
        if (newline == std::string::npos) continue;
        json line;
        try {
          line = json::parse(w.buffer.substr(0, newline));
        } catch (const json::parse_error& e) {
          line = failed_run(*w.task, std::string("worker sent a bad line: ") + e.what());
        }
        w.buffer.erase(0, newline + 1);
        record(line);
        w.task.reset();
        dispatch(w);
        continue;
      }
      // EOF: the worker died in its run.
      const int status = reap(w);
      const std::string why =
          WIFSIGNALED(status) ? "worker killed by signal " + std::to_string(WTERMSIG(status)) +
                                    " (" + ::strsignal(WTERMSIG(status)) + ")"
                              : "worker exited with status " +
                                    std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1);
      record(failed_run(*w.task, why));
      w.task.reset();
      if (next < runs.size() && g_stop_signal == 0) {
        spawn(w);
        dispatch(w);
      }
    }
    if (options.run_timeout_s > 0.0) {
      for (Worker& w : workers) {
        if (!w.task) continue;
        const double running_s = std::chrono::duration<double>(Clock::now() - w.started).count();
        if (running_s <= options.run_timeout_s) continue;
        ::kill(w.pid, SIGKILL);
        (void)reap(w);
        record(failed_run(*w.task, "timeout: still running after " +
                                       std::to_string(options.run_timeout_s) + " s"));
        w.task.reset();
        if (next < runs.size() && g_stop_signal == 0) {
          spawn(w);
          dispatch(w);
        }
      }
    }
    state.elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
    bar.update(state);
  }
  report.interrupted = g_stop_signal != 0 || next < runs.size();
  for (Worker& w : workers) {
    if (w.task && w.pid > 0) ::kill(w.pid, SIGKILL);  // interrupted: drop the run in flight
    (void)reap(w);
  }
  report.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  state.elapsed_s = report.wall_s;
  bar.finish(state);
  if (report.ran > 0 || report.interrupted) {
    writer.write(session_json("fork", options.jobs, report, !cpus.empty()));
  }
  return report;
}

RunnerReport run_in_process(const CampaignDefinition& definition, const std::vector<RunSpec>& runs,
                            ResultsWriter& writer, const RunExecutor& executor, bool progress,
                            std::uint64_t already_done, std::uint64_t selected,
                            const std::string& success_field) {
  SignalScope signals;
  RunnerReport report;
  report.selected = selected;
  report.already_done = already_done;
  ProgressState state;
  state.total = already_done + runs.size();
  state.done = 0;
  state.success_name = success_field == "truly_safe" ? "safe" : success_field;
  ProgressBar bar(progress ? stderr : nullptr, ::isatty(STDERR_FILENO) == 1);
  const auto start = Clock::now();
  state.total = runs.size();
  for (const RunSpec& spec : runs) {
    if (g_stop_signal != 0) break;
    const json line = execute_run(definition, executor, spec);
    writer.write(line);
    ++report.ran;
    ++state.done;
    if (is_error_run(line)) {
      ++report.errors;
      ++state.errors;
    }
    if (outcome_flag(line, success_field)) ++state.successes;
    state.elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
    bar.update(state);
  }
  report.interrupted = report.ran < runs.size();
  report.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  state.elapsed_s = report.wall_s;
  bar.finish(state);
  return report;
}

}  // namespace lidar_hil::campaign

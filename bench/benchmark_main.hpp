#pragma once
// The main() of every Google Benchmark program in bench/: the project's --json flag selects the
// program's JSON-lines reporter (DESIGN.md: one {"bench", "case", "metric", "value", "unit"}
// object per line); every other argument goes to Google Benchmark.

#include <cstdio>
#include <cstring>
#include <vector>

#include <benchmark/benchmark.h>

namespace lidar_hil::bench {

// Returns the process exit status: 2 for arguments Google Benchmark does not know.
inline int run_benchmarks(int argc, char** argv, benchmark::BenchmarkReporter& json_reporter) {
  bool json = false;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0) {
      json = true;
    } else {
      args.push_back(argv[i]);
    }
  }
  int count = static_cast<int>(args.size());
  benchmark::Initialize(&count, args.data());
  if (benchmark::ReportUnrecognizedArguments(count, args.data())) {
    std::fprintf(stderr, "usage: %s [--json] [Google Benchmark flags]\n", argv[0]);
    return 2;
  }
  if (json) {
    benchmark::RunSpecifiedBenchmarks(&json_reporter);
  } else {
    benchmark::RunSpecifiedBenchmarks();
  }
  benchmark::Shutdown();
  return 0;
}

}  // namespace lidar_hil::bench

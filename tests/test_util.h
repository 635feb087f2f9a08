// Helpers shared by the tests: observed convergence order and process runs.
#pragma once

#include <array>
#include <cmath>
#include <cstdio>
#include <string>

namespace marangoni::testing {

// Observed order p from errors at steps h and h/2: e(h) / e(h/2) = 2^p.
inline double observed_order(double error_coarse, double error_fine) {
  return std::log2(error_coarse / error_fine);
}

struct ProcessResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

// Runs a shell command line; returns its exit code and combined output.
inline ProcessResult run_command(const std::string& command) {
  ProcessResult r;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return r;
  std::array<char, 4096> buffer{};
  while (std::fgets(buffer.data(), buffer.size(), pipe)) r.output += buffer.data();
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace marangoni::testing

// Helpers shared by the tests: observed convergence order and process runs.
#pragma once

#include <array>
#include <cmath>
#include <cstdio>
#include <string>

namespace marangoni::testing {

// A valid open-loop scenario (a fixed spot, Tab. 3.2 liquid, Tab. 3.4 droplet)
// that the scenario tests edit one line at a time; its line numbers are part
// of their expectations.
inline constexpr const char* kFixedSpotScenario = R"([liquid]
density = 997.0
specific_heat = 4186.0
conductivity = 0.6
thickness = 1.4e-3
absorption = 70.7

[droplet]
mass = 1.66e-5
thermal_gain = -7.5e-8
drag = 1.27e-5
position = [0.0, 3e-3]

[laser]
max_power = 0.42
radius = 1.0e-3

[domain]
x = [-0.01, 0.01]
y = [-0.01, 0.01]

[time]
duration = 1.0
step = 0.01

[program]
type = "fixed"
position = [0.0, 0.0]
)";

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

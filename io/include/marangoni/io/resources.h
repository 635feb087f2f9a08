// What a run will need, estimated from the scenario before any work is done,
// so that absurd sizes (a 1e-7 m mesh, 2e9 steps, 2000 x 2000 snapshots every
// step) are refused at once with the estimate instead of running for minutes
// and ending in bad_alloc. README "Resource limits" documents the model and
// the limits; the estimate is meant to be within about 10x of the truth.
#pragma once

#include <string>

#include "marangoni/io/scenario.h"

namespace marangoni::io {

struct ResourceEstimate {
  double steps = 0.0;          // plant steps, duration / step
  double unknowns = 0.0;       // FE free nodes, spectral modes; 0 for the pulse sum
  double history_terms = 0.0;  // pulse sum: pulses held at the end of the run
  double snapshots = 0.0;      // field snapshots
  double mpc_solves = 0.0;
  double memory_bytes = 0.0;   // peak
  double seconds = 0.0;        // wall time on one core
  // The key whose value drives the larger of memory and time (for messages).
  std::string memory_key, time_key;
  std::string text() const;    // e.g. "6.0e+02 steps, 2028 unknowns, ~12 MB, ~3.1 s"
};

struct ResourceLimits {
  double memory_bytes = 0.0;  // default: half of the memory this process may use
  double seconds = 3600.0;    // estimated wall time
};

// Half the smallest of the physical memory, the cgroup's memory.max and
// RLIMIT_AS / RLIMIT_DATA; the time limit is one hour.
ResourceLimits default_resource_limits();

ResourceEstimate estimate_resources(const Scenario& scenario);

// False, with *error naming the file and the key that drives the estimate,
// when the estimate exceeds a limit.
bool check_resources(const Scenario& scenario, const std::string& file, const ResourceLimits& limits,
                     ResourceEstimate* estimate, ScenarioError* error);

}  // namespace marangoni::io

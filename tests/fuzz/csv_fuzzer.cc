// libFuzzer harness: the CSV readers (laser programs "t,x,y,power",
// reference paths "x,y" and tracked experiments
// "t,laser_x,laser_y,laser_on,droplet_x,droplet_y") on arbitrary bytes, given
// to them as a file.
// Checked beyond "no crash, no sanitizer report, no exception": what they
// accept satisfies what csv.h promises (finite numbers, >= 2 rows, laser
// times strictly increasing, powers >= 0); a rejection says why.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "input_file.h"
#include "marangoni/io/csv.h"
#include "marangoni/io/tracked_data.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace marangoni::io;
  static marangoni::fuzz::InputFile file(marangoni::fuzz::InputFile::kMemory);
  const std::string& path = file.write(data, size);

  std::vector<marangoni::mpc::LaserSample> samples;
  CsvError error;
  if (read_laser_csv(path, &samples, &error)) {
    if (samples.size() < 2) __builtin_trap();
    for (std::size_t i = 0; i < samples.size(); ++i) {
      const auto& s = samples[i];
      if (!std::isfinite(s.time) || !s.position.allFinite() || !std::isfinite(s.power) ||
          s.power < 0.0)
        __builtin_trap();
      if (i > 0 && !(s.time > samples[i - 1].time)) __builtin_trap();
    }
  } else if (error.message.empty()) {
    __builtin_trap();
  }

  std::vector<std::vector<double>> rows;
  CsvError path_error;
  if (read_numeric_csv(path, {"x", "y"}, {"m", "m"}, &rows, &path_error)) {
    if (rows.size() < 2) __builtin_trap();
    for (const auto& r : rows)
      if (r.size() != 2 || !std::isfinite(r[0]) || !std::isfinite(r[1])) __builtin_trap();
  } else if (path_error.message.empty()) {
    __builtin_trap();
  }

  // Tracked experiments: >= 3 frames, times finite and strictly increasing,
  // laser_on 0 or 1, a droplet either finite or dropped (both NaN).
  TrackedData tracked;
  CsvError tracked_error;
  if (read_tracked_csv(path, &tracked, &tracked_error)) {
    if (tracked.size() < kMinTrackedFrames) __builtin_trap();
    for (std::size_t i = 0; i < tracked.size(); ++i) {
      if (!std::isfinite(tracked.time[i]) || !tracked.laser_position[i].allFinite()) __builtin_trap();
      if (tracked.laser_power[i] != 0.0 && tracked.laser_power[i] != 1.0) __builtin_trap();
      const auto& d = tracked.droplet_position[i];
      if (!d.allFinite() && !(std::isnan(d.x()) && std::isnan(d.y()))) __builtin_trap();
      if (i > 0 && !(tracked.time[i] > tracked.time[i - 1])) __builtin_trap();
    }
  } else if (tracked_error.message.empty()) {
    __builtin_trap();
  }
  return 0;
}

// Tracked experiments: what a camera saw of the droplet frame by frame, the
// laser program that ran meanwhile and, where the source knows it, the truth
// (seed §3.1: EXP1-EXP3 filmed at 8 fps, Tab. 3.1). The input of the state
// estimators (marangoni::estimation) and of `marangoni estimate`.
//
// Sources (README "marangoni estimate"):
//  - a tracked CSV "t,laser_x,laser_y,laser_on,droplet_x,droplet_y" (s, m, m,
//    0|1, m, m): one row per frame, times strictly increasing, at least three
//    frames; a dropped frame leaves both droplet cells empty;
//  - an archive of `marangoni simulate` / `mpc` (/timeseries/*, every plant
//    step: the truth is known, and the droplet "measurements" are the truth
//    itself until a synthetic camera (synthetic_experiment.h) samples them);
//  - an archive of `marangoni gantry run` (/hw/camera/t and /hw/camera/droplet
//    are the frames; the laser at the frame times from /timeseries; no truth).
#pragma once

#include <string>
#include <vector>

#include "marangoni/io/csv.h"
#include "marangoni/solvers/types.h"

namespace marangoni::io {

enum class TrackedSource { kCsv, kSimulation, kGantry, kSynthetic };
const char* to_string(TrackedSource source);

struct TrackedData {
  TrackedSource source = TrackedSource::kCsv;
  std::string file;           // where it was read from (messages)
  std::string scenario_text;  // an archive's /scenario/text (empty for a CSV)
  std::string scenario_path;  // and its /scenario path attribute (anchors a CSV program)
  std::vector<double> time;                       // s, N strictly increasing frame times
  std::vector<solvers::Vec2> laser_position;      // m, N
  // W, N; a CSV only says on (1) or off (0): laser_power_in_watts is then false.
  std::vector<double> laser_power;
  bool laser_power_in_watts = true;
  // m, N; (NaN, NaN) where the frame was dropped (no droplet found).
  std::vector<solvers::Vec2> droplet_position;
  // Truth at the frame times, each either empty or N long.
  std::vector<solvers::Vec2> true_position;  // m
  std::vector<solvers::Vec2> true_velocity;  // m/s
  std::vector<solvers::Vec2> true_gradient;  // K/m, grad w at the droplet
  // The gantry where the source has it (empty or N long): the spot's velocity
  // and the axis currents at the frame times (simulate with gantry dynamics,
  // gantry run).
  std::vector<solvers::Vec2> gantry_velocity;  // m/s
  std::vector<solvers::Vec2> gantry_current;   // A
  std::size_t size() const { return time.size(); }
  bool has_truth() const { return !true_position.empty(); }
  std::size_t dropped_frames() const;
  bool dropped(std::size_t i) const;
};

// The tracked CSV format (README "marangoni estimate"). Rules: the header is
// exactly t,laser_x,laser_y,laser_on,droplet_x,droplet_y; '#' lines and blank
// lines are skipped; every cell is a finite decimal number (no NaN or inf
// literals) except that a dropped frame leaves droplet_x and droplet_y both
// empty; laser_on is 0 or 1; t strictly increases (a repeated time is an
// error); at least kMinTrackedFrames rows; lines of at most kMaxCsvLine
// characters; a regular file of at most kMaxCsvBytes. The first rule broken
// is reported as a CsvError naming the file, the line, the column and why.
inline constexpr std::size_t kMinTrackedFrames = 3;

// series at time t by linear interpolation between the samples at `time`
// (increasing): exact at a sample, clamped to the ends outside them.
solvers::Vec2 interpolate_at(const std::vector<double>& time,
                             const std::vector<solvers::Vec2>& series, double t);
bool read_tracked_csv(const std::string& path, TrackedData* data, CsvError* error);

// Writes `data` in that format (laser_on = power > 0; positions with 17
// significant digits, so that reading it back gives the same doubles), after
// a '#' line naming the source and, when given, a '#' line of `comment`
// (e.g. the command that made it). Written to PATH.partial and renamed. False
// with *error naming the file on failure.
bool write_tracked_csv(const std::string& path, const TrackedData& data, std::string* error,
                       const std::string& comment = "");

// Reads the frames of an archive of simulate/mpc (every recorded step a
// frame, truth attached) or of gantry run (/hw/camera). Validates what it
// uses: datasets present, lengths agreeing, finite values, t strictly
// increasing (gantry: /hw/camera/t), at least kMinTrackedFrames frames. On
// failure *error names the file and the dataset.
bool read_tracked_archive(const std::string& path, TrackedData* data, std::string* error);

// Either reader by the file's extension: .h5/.hdf5 an archive, else a CSV.
bool read_tracked(const std::string& path, TrackedData* data, std::string* error);

// The checks the readers make, on data built in memory (synthetic data, tests):
// lengths, finite values, strictly increasing time, both or neither droplet
// coordinate NaN. False with *error saying what breaks.
bool validate_tracked(const TrackedData& data, std::string* error);

}  // namespace marangoni::io

// HDF5 run archives: one file per run, readable by h5py and MATLAB. The
// schema is documented in README.md ("Archive schema"). Files are written
// atomically: into a temporary file beside the target, flushed to disk, then
// renamed over it, so a killed run leaves either no file or the previous one.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "marangoni/solvers/plant.h"

namespace marangoni::io {

struct Provenance {
  std::string engine_version;
  std::string git_commit;
  std::string scenario_path;
  std::string scenario_text;  // the full scenario file as read
  std::string command_line;
  std::string created_utc;    // ISO 8601
  std::string host;
  bool operator==(const Provenance&) const = default;
};

// One row per recorded plant step; vectors are stored as N x 2 (row-major).
struct TimeSeries {
  std::vector<double> time;              // s
  std::vector<double> laser_position;    // m
  std::vector<double> laser_target;      // m
  std::vector<double> laser_power;       // W
  std::vector<double> gantry_velocity;   // m/s
  std::vector<double> gantry_current;    // A
  std::vector<double> droplet_position;  // m
  std::vector<double> droplet_velocity;  // m/s
  std::vector<double> temperature;       // K, rise at the droplet
  std::vector<double> gradient;          // K/m, at the droplet
  std::size_t size() const { return time.size(); }
  void append(const solvers::PlantState& s);
  bool operator==(const TimeSeries&) const = default;
};

// Temperature-rise fields on a regular grid at chosen times.
struct Snapshots {
  std::vector<double> x, y;         // grid coordinates, m (nx, ny)
  std::vector<double> time;         // s (M)
  std::vector<double> temperature;  // K, M x ny x nx, row-major
  bool operator==(const Snapshots&) const = default;
};

// A double array of any shape with its unit, stored at a path such as
// "mpc/solves/cost" (groups are created as needed).
struct Dataset {
  std::vector<std::size_t> shape;
  std::vector<double> values;  // row-major, prod(shape) values
  std::string units;
  bool operator==(const Dataset&) const = default;
};

// The top-level groups that hold `datasets` (each optional).
inline constexpr const char* kDatasetGroups[] = {"mpc", "hw", "estimation", "identification", "ocp"};
// Datasets that may hold NaN (never infinity), where README "Archive schema"
// says what a NaN means: a dropped frame's measurement and what it leaves
// undefined (its innovation, NIS). Every other value of an archive is finite.
bool dataset_allows_nan(const std::string& name);

struct Archive {
  Provenance provenance;
  TimeSeries series;
  Snapshots snapshots;
  std::map<std::string, double> summary;  // stored as attributes of /summary
  // Further datasets under the groups of kDatasetGroups (e.g. every MPC solve).
  std::map<std::string, Dataset> datasets;
  // Text under the same groups, one string per row (1-D fixed-length UTF-8
  // strings: h5py reads bytes, MATLAB h5read a char array), e.g. every line
  // a gantry controller sent.
  std::map<std::string, std::vector<std::string>> texts;
  bool operator==(const Archive&) const = default;
};

// Returns false with a message naming the file on failure; `path` is then untouched.
// Writes FILE.partial-<pid>, fsyncs it and renames it over FILE; SIGINT, SIGTERM
// and SIGHUP that arrive meanwhile are held until the rename is done (then
// delivered as before), and stale FILE.partial-<pid> of processes that are gone
// are removed first.
bool write_archive(const std::string& path, const Archive& archive, std::string* error);

// Whether an archive may be written to `path`, asked before any work: a new
// name in an existing folder we may write to, or an existing regular file we
// may write that is none of `inputs` (the scenario, its CSV files). Refused: a
// symbolic link, a device (e.g. /dev/null), a FIFO, a socket, a directory, an
// unwritable file or folder. *error says which, naming the path.
bool check_output_path(const std::string& path, const std::vector<std::string>& inputs,
                       std::string* error);

// Removes FILE.partial-<pid> files beside `path` whose process has exited
// (left by a kill -9); returns how many.
int remove_stale_partials(const std::string& path);
bool read_archive(const std::string& path, Archive* archive, std::string* error);

// The schema of README "Archive schema" beyond what read_archive needs to read:
// every time series has N rows (N >= 1, t non-decreasing), vectors N x 2,
// snapshots M x ny x nx, every dataset prod(shape) values, every value finite,
// and an /mpc group the series and solves that `plot` draws, of matching
// lengths. False with *error naming the first dataset that breaks it.
bool validate_archive(const Archive& archive, std::string* error);

// Provenance for this process: version, commit, UTC time, host.
Provenance current_provenance(const std::string& scenario_path, const std::string& scenario_text,
                              const std::string& command_line);

}  // namespace marangoni::io

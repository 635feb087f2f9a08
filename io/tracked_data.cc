#include "marangoni/io/tracked_data.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>

#include "marangoni/io/archive.h"

namespace marangoni::io {
namespace {

using solvers::Vec2;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const char* const kColumns[] = {"t", "laser_x", "laser_y", "laser_on", "droplet_x", "droplet_y"};
const char* const kUnits[] = {"s", "m", "m", "0 or 1", "m", "m"};
constexpr std::size_t kNumColumns = std::size(kColumns);
constexpr const char* kHeader = "t,laser_x,laser_y,laser_on,droplet_x,droplet_y";


bool is_nan_or_inf_literal(std::string cell) {
  for (char& c : cell) c = char(std::tolower(static_cast<unsigned char>(c)));
  if (!cell.empty() && (cell[0] == '+' || cell[0] == '-')) cell.erase(0, 1);
  return cell.rfind("nan", 0) == 0 || cell.rfind("inf", 0) == 0;
}

// One row's cells as numbers; an empty droplet cell is NaN. False with *error.
bool parse_row(const std::string& path, int line_no, const std::vector<std::string>& cells,
               double* v, CsvError* error) {
  for (std::size_t c = 0; c < kNumColumns; ++c) {
    const std::string& cell = cells[c];
    if (cell.empty()) {
      if (c >= 4) {
        v[c] = kNaN;
        continue;
      }
      *error = {path, line_no, kColumns[c],
                fmt::format("is empty: only droplet_x and droplet_y may be empty (both, a dropped frame)")};
      return false;
    }
    if (is_nan_or_inf_literal(cell)) {
      *error = {path, line_no, kColumns[c],
                fmt::format("'{}' is not allowed: values must be finite ({}){}", cell, kUnits[c],
                            c >= 4 ? "; a dropped frame leaves droplet_x and droplet_y empty" : "")};
      return false;
    }
    const auto [end, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v[c]);
    if (ec != std::errc() || end != cell.data() + cell.size() || !std::isfinite(v[c])) {
      *error = {path, line_no, kColumns[c], fmt::format("'{}' is not a finite number ({})", cell, kUnits[c])};
      return false;
    }
  }
  if (std::isnan(v[4]) != std::isnan(v[5])) {
    const bool x_empty = std::isnan(v[4]);
    *error = {path, line_no, x_empty ? "droplet_x" : "droplet_y",
              fmt::format("is empty but {} is not: a dropped frame leaves both droplet cells empty",
                          x_empty ? "droplet_y" : "droplet_x")};
    return false;
  }
  if (v[3] != 0.0 && v[3] != 1.0) {
    *error = {path, line_no, "laser_on", fmt::format("'{}' must be 0 (off) or 1 (on)", cells[3])};
    return false;
  }
  return true;
}

// Linear interpolation of the rows of `values` (n x width, row-major) at t,
// clamped to the ends; `time` non-decreasing.
double interpolate(const std::vector<double>& time, const std::vector<double>& values, std::size_t width,
                   std::size_t column, double t) {
  const std::size_t n = time.size();
  if (t <= time.front()) return values[column];
  if (t >= time.back()) return values[(n - 1) * width + column];
  const std::size_t hi = std::size_t(std::upper_bound(time.begin(), time.end(), t) - time.begin());
  const std::size_t lo = hi - 1;
  const double span = time[hi] - time[lo];
  const double w = span > 0.0 ? (t - time[lo]) / span : 0.0;
  return (1.0 - w) * values[lo * width + column] + w * values[hi * width + column];
}

// The last row at or before t (a held value such as the laser power).
double held(const std::vector<double>& time, const std::vector<double>& values, double t) {
  const auto it = std::upper_bound(time.begin(), time.end(), t);
  return values[it == time.begin() ? 0 : std::size_t(it - time.begin()) - 1];
}

std::vector<Vec2> pairs(const std::vector<double>& v) {
  std::vector<Vec2> out(v.size() / 2);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = {v[2 * i], v[2 * i + 1]};
  return out;
}

bool all_finite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// Times strictly increasing: the row (1-based) that breaks it, 0 if none.
std::size_t first_non_increasing(const std::vector<double>& t) {
  for (std::size_t i = 1; i < t.size(); ++i)
    if (!(t[i] > t[i - 1])) return i + 1;
  return 0;
}

bool read_simulation(const std::string& path, const Archive& a, TrackedData* out, std::string* error) {
  const TimeSeries& s = a.series;
  const std::size_t n = s.time.size();
  const std::pair<const char*, const std::vector<double>*> used[] = {
      {"t", &s.time}, {"laser_power", &s.laser_power},
      {"laser_position", &s.laser_position}, {"droplet_position", &s.droplet_position},
      {"droplet_velocity", &s.droplet_velocity}, {"gradient", &s.gradient},
      {"gantry_velocity", &s.gantry_velocity}, {"gantry_current", &s.gantry_current}};
  for (std::size_t i = 0; i < std::size(used); ++i) {
    const auto& [name, v] = used[i];
    const std::size_t want = i < 2 ? n : 2 * n;
    if (v->size() != want) {
      *error = fmt::format("{}: /timeseries/{} has {} values; /timeseries/t has {} rows, so {} are expected",
                           path, name, v->size(), n, want);
      return false;
    }
    if (!all_finite(*v)) {
      *error = fmt::format("{}: /timeseries/{} holds NaN or infinite values", path, name);
      return false;
    }
  }
  if (n < kMinTrackedFrames) {
    *error = fmt::format("{}: /timeseries/t has {} rows; at least {} frames are needed", path, n, kMinTrackedFrames);
    return false;
  }
  if (const std::size_t row = first_non_increasing(s.time)) {
    *error = fmt::format("{}: /timeseries/t does not strictly increase at row {} ({} s after {} s)", path, row,
                         s.time[row - 1], s.time[row - 2]);
    return false;
  }
  TrackedData d;
  d.source = TrackedSource::kSimulation;
  d.time = s.time;
  d.laser_position = pairs(s.laser_position);
  d.laser_power = s.laser_power;
  d.droplet_position = pairs(s.droplet_position);
  d.true_position = d.droplet_position;
  d.true_velocity = pairs(s.droplet_velocity);
  d.true_gradient = pairs(s.gradient);
  d.gantry_velocity = pairs(s.gantry_velocity);
  d.gantry_current = pairs(s.gantry_current);
  *out = std::move(d);
  return true;
}

bool read_gantry(const std::string& path, const Archive& a, TrackedData* out, std::string* error) {
  auto dataset = [&](const std::string& name, std::size_t cols, const Dataset** d) {
    const auto it = a.datasets.find(name);
    if (it == a.datasets.end()) {
      *error = fmt::format("{}: /{} is missing (a gantry run archive has it)", path, name);
      return false;
    }
    const auto& shape = it->second.shape;
    const bool ok = cols ? shape.size() == 2 && shape[1] == cols : shape.size() == 1;
    if (!ok || it->second.values.size() != (shape.empty() ? 0 : shape[0]) * std::max<std::size_t>(cols, 1)) {
      *error = fmt::format("{}: /{} has the wrong shape (expected N{})", path, name, cols ? " x 2" : "");
      return false;
    }
    if (!all_finite(it->second.values)) {
      *error = fmt::format("{}: /{} holds NaN or infinite values", path, name);
      return false;
    }
    *d = &it->second;
    return true;
  };
  const Dataset *t = nullptr, *xy = nullptr;
  if (!dataset("hw/camera/t", 0, &t) || !dataset("hw/camera/droplet", 2, &xy)) return false;
  const std::size_t n = t->shape[0];
  if (xy->shape[0] != n) {
    *error = fmt::format("{}: /hw/camera/droplet has {} rows; /hw/camera/t has {}", path, xy->shape[0], n);
    return false;
  }
  if (n < kMinTrackedFrames) {
    *error = fmt::format("{}: /hw/camera/t has {} frames; at least {} are needed", path, n, kMinTrackedFrames);
    return false;
  }
  if (const std::size_t row = first_non_increasing(t->values)) {
    *error = fmt::format("{}: /hw/camera/t does not strictly increase at row {} ({} s after {} s)", path, row,
                         t->values[row - 1], t->values[row - 2]);
    return false;
  }
  const TimeSeries& s = a.series;
  const std::size_t m = s.time.size();
  if (m == 0 || s.laser_position.size() != 2 * m || s.laser_power.size() != m || s.gantry_velocity.size() != 2 * m ||
      s.gantry_current.size() != 2 * m) {
    *error = fmt::format("{}: /timeseries (the laser during the run) is empty or its lengths disagree with "
                         "/timeseries/t", path);
    return false;
  }
  for (const auto* v : {&s.time, &s.laser_position, &s.laser_power, &s.gantry_velocity, &s.gantry_current})
    if (!all_finite(*v)) {
      *error = fmt::format("{}: /timeseries holds NaN or infinite values", path);
      return false;
    }
  TrackedData d;
  d.source = TrackedSource::kGantry;
  d.time = t->values;
  d.droplet_position = pairs(xy->values);
  for (double ti : d.time) {
    d.laser_position.emplace_back(interpolate(s.time, s.laser_position, 2, 0, ti),
                                  interpolate(s.time, s.laser_position, 2, 1, ti));
    d.laser_power.push_back(held(s.time, s.laser_power, ti));
    d.gantry_velocity.emplace_back(interpolate(s.time, s.gantry_velocity, 2, 0, ti),
                                   interpolate(s.time, s.gantry_velocity, 2, 1, ti));
    d.gantry_current.emplace_back(interpolate(s.time, s.gantry_current, 2, 0, ti),
                                  interpolate(s.time, s.gantry_current, 2, 1, ti));
  }
  *out = std::move(d);
  return true;
}

}  // namespace

const char* to_string(TrackedSource source) {
  switch (source) {
    case TrackedSource::kCsv: return "tracked CSV";
    case TrackedSource::kSimulation: return "simulation archive";
    case TrackedSource::kGantry: return "gantry run archive";
    case TrackedSource::kSynthetic: return "synthetic camera";
  }
  return "?";
}

bool TrackedData::dropped(std::size_t i) const { return std::isnan(droplet_position[i].x()); }

Vec2 interpolate_at(const std::vector<double>& time, const std::vector<Vec2>& series, double t) {
  if (t <= time.front()) return series.front();
  if (t >= time.back()) return series.back();
  const std::size_t hi = std::size_t(std::lower_bound(time.begin(), time.end(), t) - time.begin());
  if (time[hi] == t) return series[hi];
  const double w = (t - time[hi - 1]) / (time[hi] - time[hi - 1]);
  return (1.0 - w) * series[hi - 1] + w * series[hi];
}

std::size_t TrackedData::dropped_frames() const {
  std::size_t k = 0;
  for (std::size_t i = 0; i < size(); ++i) k += dropped(i) ? 1 : 0;
  return k;
}

bool read_tracked_csv(const std::string& path, TrackedData* data, CsvError* error) {
  std::string text, why;
  if (!read_input_file(path, kMaxCsvBytes, &text, &why)) {
    *error = {path, 0, "", "the CSV file " + why};
    return false;
  }
  TrackedData d;
  d.source = TrackedSource::kCsv;
  d.file = path;
  d.laser_power_in_watts = false;
  int line_no = 0, previous_line = 0;
  bool header_seen = false;
  const bool walked = for_each_csv_row(path, text, error, [&](int line, const std::vector<std::string>& cells) {
    if (!header_seen) {
      if (cells != std::vector<std::string>(std::begin(kColumns), std::end(kColumns))) {
        *error = {path, line, "",
                  fmt::format("the header must be exactly: {} (s, m, m, 0 or 1, m, m)", kHeader)};
        return false;
      }
      header_seen = true;
      return true;
    }
    if (cells.size() != kNumColumns) {
      *error = {path, line, "",
                fmt::format("expected {} values ({}), found {}", kNumColumns, kHeader, cells.size())};
      return false;
    }
    double v[kNumColumns];
    if (!parse_row(path, line, cells, v, error)) return false;
    if (!d.time.empty() && !(v[0] > d.time.back())) {
      *error = {path, line, "t",
                v[0] == d.time.back()
                    ? fmt::format("{} s repeats the time of the previous frame (line {}): times must strictly "
                                  "increase", cells[0], previous_line)
                    : fmt::format("{} s comes before the previous frame's {} s (line {}): times must strictly "
                                  "increase", cells[0], d.time.back(), previous_line)};
      return false;
    }
    d.time.push_back(v[0]);
    d.laser_position.emplace_back(v[1], v[2]);
    d.laser_power.push_back(v[3]);
    d.droplet_position.emplace_back(v[4], v[5]);
    previous_line = line;
    return true;
  }, &line_no);
  if (!walked) return false;
  if (!header_seen) {
    *error = {path, line_no, "", fmt::format("has no header line; it must be exactly: {}", kHeader)};
    return false;
  }
  if (d.size() < kMinTrackedFrames) {
    *error = {path, line_no, "",
              fmt::format("has {} frames; at least {} are needed", d.size(), kMinTrackedFrames)};
    return false;
  }
  *data = std::move(d);
  return true;
}

bool write_tracked_csv(const std::string& path, const TrackedData& data, std::string* error,
                       const std::string& comment) {
  std::string why;
  if (!validate_tracked(data, &why)) {
    *error = fmt::format("{}: not written: {}", path, why);
    return false;
  }
  std::string out = fmt::format("# {} frames from a {}{}\n", data.size(), to_string(data.source),
                                data.file.empty() ? "" : " (" + data.file + ")");
  if (!comment.empty()) out += "# " + comment.substr(0, std::min(comment.find('\n'), kMaxCsvLine - 2)) + "\n";
  out += std::string(kHeader) + "\n";
  for (std::size_t i = 0; i < data.size(); ++i) {
    const Vec2& x = data.droplet_position[i];
    out += fmt::format("{:.17g},{:.17g},{:.17g},{},", data.time[i], data.laser_position[i].x(),
                       data.laser_position[i].y(), data.laser_power[i] > 0.0 ? 1 : 0);
    out += data.dropped(i) ? std::string(",") : fmt::format("{:.17g},{:.17g}", x.x(), x.y());
    out += '\n';
  }
  const std::string partial = path + ".partial";
  std::FILE* f = std::fopen(partial.c_str(), "wb");
  if (!f) {
    *error = fmt::format("{}: cannot create", partial);
    return false;
  }
  const bool ok = std::fwrite(out.data(), 1, out.size(), f) == out.size();
  if (std::fclose(f) != 0 || !ok) {
    std::remove(partial.c_str());
    *error = fmt::format("{}: cannot write", path);
    return false;
  }
  std::error_code ec;
  std::filesystem::rename(partial, path, ec);
  if (ec) {
    std::remove(partial.c_str());
    *error = fmt::format("{}: cannot rename into place: {}", path, ec.message());
    return false;
  }
  return true;
}

bool read_tracked_archive(const std::string& path, TrackedData* data, std::string* error) {
  Archive a;
  if (!read_archive(path, &a, error)) return false;
  // An archive of identify or estimate has a /timeseries too, but it is a
  // model's trajectory, not what a camera saw.
  for (const auto& [name, dataset] : a.datasets) {
    for (const char* group : {"identification/", "estimation/"}) {
      if (name.rfind(group, 0) != 0) continue;
      *error = fmt::format("{}: an archive of marangoni {} (its /timeseries is a model's, not a tracked experiment); "
                           "tracked data are a CSV or an archive of simulate, mpc or gantry run",
                           path, group[0] == 'i' ? "identify" : "estimate");
      return false;
    }
  }
  TrackedData d;
  const bool ok = a.datasets.count("hw/camera/t") || a.datasets.count("hw/camera/droplet")
                      ? read_gantry(path, a, &d, error)
                      : read_simulation(path, a, &d, error);
  if (!ok) return false;
  d.file = path;
  d.scenario_text = a.provenance.scenario_text;
  d.scenario_path = a.provenance.scenario_path;
  *data = std::move(d);
  return true;
}

bool read_tracked(const std::string& path, TrackedData* data, std::string* error) {
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".h5" || ext == ".hdf5") return read_tracked_archive(path, data, error);
  CsvError csv;
  if (read_tracked_csv(path, data, &csv)) return true;
  *error = csv.what();
  return false;
}

bool validate_tracked(const TrackedData& d, std::string* error) {
  const std::size_t n = d.size();
  auto fail = [error](const std::string& why) {
    *error = why;
    return false;
  };
  if (n < kMinTrackedFrames) return fail(fmt::format("{} frames; at least {} are needed", n, kMinTrackedFrames));
  if (d.laser_position.size() != n || d.laser_power.size() != n || d.droplet_position.size() != n)
    return fail("the laser and droplet series must have one entry per frame");
  for (const auto* v : {&d.true_position, &d.true_velocity, &d.true_gradient, &d.gantry_velocity, &d.gantry_current})
    if (!v->empty() && v->size() != n) return fail("each truth or gantry series must be empty or one per frame");
  if (!all_finite(d.time)) return fail("a frame time is NaN or infinite");
  if (const std::size_t row = first_non_increasing(d.time))
    return fail(fmt::format("the frame times do not strictly increase at frame {}", row));
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2& x = d.droplet_position[i];
    if (std::isnan(x.x()) != std::isnan(x.y()) || std::isinf(x.x()) || std::isinf(x.y()))
      return fail(fmt::format("frame {}: a droplet position must be finite or (NaN, NaN), a dropped frame", i + 1));
    if (!d.laser_position[i].allFinite() || !std::isfinite(d.laser_power[i]))
      return fail(fmt::format("frame {}: the laser position or power is not finite", i + 1));
  }
  for (const auto* v : {&d.true_position, &d.true_velocity, &d.true_gradient, &d.gantry_velocity, &d.gantry_current})
    for (const Vec2& x : *v)
      if (!x.allFinite()) return fail("a truth or gantry value is not finite");
  return true;
}

}  // namespace marangoni::io

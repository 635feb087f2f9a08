#include "marangoni/io/archive.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <dirent.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <tuple>
#include <cerrno>
#include <filesystem>

#include <cstdio>
#include <cstring>
#include <ctime>
#include <stdexcept>

#include "marangoni/config.h"

namespace marangoni::io {
namespace internal {
const char* git_commit();  // generated at build time
}
namespace {

constexpr const char* kFormat = "marangoni-archive";
constexpr int kFormatVersion = 1;

struct H5Failure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Owns one HDF5 identifier.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(id), close_(close) {
    if (id_ < 0) throw H5Failure(what);
  }
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(Handle&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  operator hid_t() const { return id_; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

void check(herr_t status, const std::string& what) {
  if (status < 0) throw H5Failure(what);
}

Handle string_type(std::size_t length) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "string type");
  check(H5Tset_size(type, std::max<std::size_t>(length, 1)), "string size");
  check(H5Tset_strpad(type, H5T_STR_NULLTERM), "string padding");
  check(H5Tset_cset(type, H5T_CSET_UTF8), "string charset");
  return type;
}

void write_string_attribute(hid_t object, const std::string& name, const std::string& value) {
  Handle type = string_type(value.size() + 1);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "scalar space");
  Handle attr(H5Acreate2(object, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
              "attribute " + name);
  check(H5Awrite(attr, type, value.c_str()), "attribute " + name);
}

void write_number_attribute(hid_t object, const std::string& name, double value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "scalar space");
  Handle attr(H5Acreate2(object, name.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT),
              H5Aclose, "attribute " + name);
  check(H5Awrite(attr, H5T_NATIVE_DOUBLE, &value), "attribute " + name);
}

void write_string_dataset(hid_t group, const std::string& name, const std::string& value) {
  Handle type = string_type(value.size() + 1);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose, "scalar space");
  Handle ds(H5Dcreate2(group, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
            H5Dclose, "dataset " + name);
  check(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, value.c_str()), "dataset " + name);
}

// A double dataset of shape `dims` with a "units" attribute; chunked and
// deflate-compressed when `chunk` is given.
void write_doubles(hid_t group, const std::string& name, const std::vector<hsize_t>& dims,
                   const std::vector<double>& data, const std::string& units,
                   const std::vector<hsize_t>& chunk = {}) {
  hsize_t count = 1;
  for (hsize_t d : dims) count *= d;
  if (count != data.size()) throw H5Failure("dataset " + name + ": size mismatch");
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose, "space " + name);
  Handle props(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "properties " + name);
  if (!chunk.empty() && count > 0) {
    check(H5Pset_chunk(props, int(chunk.size()), chunk.data()), "chunk " + name);
    if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) check(H5Pset_deflate(props, 4), "deflate " + name);
  }
  Handle ds(H5Dcreate2(group, name.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT, props, H5P_DEFAULT),
            H5Dclose, "dataset " + name);
  if (count > 0) {
    check(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()),
          "dataset " + name);
  }
  write_string_attribute(ds, "units", units);
}

Handle create_group(hid_t parent, const std::string& name) {
  return Handle(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                "group " + name);
}

// Creates the groups of "group/sub/name" on the way; the first component
// must be one of kDatasetGroups.
void create_parent_groups(hid_t file, const std::string& path) {
  const auto slash = path.find('/');
  const std::string top = path.substr(0, slash);
  bool allowed = false;
  for (const char* g : kDatasetGroups) allowed = allowed || top == g;
  if (!allowed || slash == std::string::npos || path.back() == '/')
    throw H5Failure("dataset path " + path + " is not under one of the groups mpc/, hw/, estimation/");
  std::size_t at = 0;
  for (std::size_t next; (next = path.find('/', at)) != std::string::npos; at = next + 1) {
    const std::string group = path.substr(0, next);
    if (H5Lexists(file, group.c_str(), H5P_DEFAULT) <= 0)
      Handle(H5Gcreate2(file, group.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
             "group " + group);
  }
}

void write_dataset_at(hid_t file, const std::string& path, const Dataset& d) {
  create_parent_groups(file, path);
  const std::vector<hsize_t> dims(d.shape.begin(), d.shape.end());
  write_doubles(file, path, dims, d.values, d.units);
}

void write_texts_at(hid_t file, const std::string& path, const std::vector<std::string>& rows) {
  create_parent_groups(file, path);
  std::size_t width = 1;
  for (const auto& r : rows) width = std::max(width, r.size() + 1);
  Handle type = string_type(width);
  const hsize_t n = rows.size();
  Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose, "space " + path);
  Handle ds(H5Dcreate2(file, path.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose,
            "dataset " + path);
  std::vector<char> buffer(width * rows.size(), '\0');
  for (std::size_t i = 0; i < rows.size(); ++i) std::copy(rows[i].begin(), rows[i].end(), buffer.begin() + i * width);
  if (n > 0) check(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), "dataset " + path);
}

// The bytes all datasets of one file may unpack to, together: what the file
// can hold at deflate's best ratio (1032:1) -- unallocated chunks read back as
// fill values at no cost in the file, so the budget is shared, not per dataset.
// A corrupt header that declares 1e18 values is refused before anything is
// allocated.
thread_local double t_bytes_left = 0.0;

void check_size(double bytes, const std::string& name) {
  if (!(bytes <= t_bytes_left))
    throw H5Failure(fmt::format("{} declares {:.3g} bytes, more than the file can hold", name, bytes));
  t_bytes_left -= bytes;
}

std::string read_string(hid_t object, bool attribute, const std::string& name) {
  hid_t id = attribute ? H5Aopen(object, name.c_str(), H5P_DEFAULT)
                       : H5Dopen2(object, name.c_str(), H5P_DEFAULT);
  Handle h(id, attribute ? H5Aclose : H5Dclose, "cannot open " + name);
  Handle type(attribute ? H5Aget_type(h) : H5Dget_type(h), H5Tclose, "type of " + name);
  if (H5Tget_class(type) != H5T_STRING || H5Tis_variable_str(type) > 0)
    throw H5Failure(name + " is not a fixed-length string");
  check_size(double(H5Tget_size(type)), name);
  {  // one string: a longer dataspace would be read past the buffer
    Handle space(attribute ? H5Aget_space(h) : H5Dget_space(h), H5Sclose, "space of " + name);
    if (H5Sget_simple_extent_npoints(space) != 1) throw H5Failure(name + " is not a single string");
  }
  std::string buffer(H5Tget_size(type), '\0');
  Handle mem = string_type(buffer.size());
  check(attribute ? H5Aread(h, mem, buffer.data())
                  : H5Dread(h, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()),
        "read " + name);
  return std::string(buffer.c_str());
}

std::vector<double> read_doubles(hid_t group, const std::string& name) {
  Handle ds(H5Dopen2(group, name.c_str(), H5P_DEFAULT), H5Dclose, "cannot open dataset " + name);
  Handle space(H5Dget_space(ds), H5Sclose, "space of " + name);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  if (n < 0) throw H5Failure("space of " + name);
  check_size(8.0 * double(n), name);
  std::vector<double> out(static_cast<std::size_t>(n));
  if (n > 0) check(H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "read " + name);
  return out;
}

struct DatasetVisit {
  std::string prefix;
  std::map<std::string, Dataset>* out;
  std::map<std::string, std::vector<std::string>>* texts;
  std::string error;
};

std::vector<std::string> read_texts(hid_t ds, const std::string& name) {
  Handle file_type(H5Dget_type(ds), H5Tclose, name);
  if (H5Tis_variable_str(file_type) > 0) throw H5Failure(name + ": variable-length strings are not written here");
  const std::size_t width = H5Tget_size(file_type);
  Handle space(H5Dget_space(ds), H5Sclose, name);
  if (H5Sget_simple_extent_ndims(space) != 1) throw H5Failure(name + ": a text dataset must be 1-D");
  hsize_t n = 0;
  H5Sget_simple_extent_dims(space, &n, nullptr);
  check_size(double(width) * double(n), name);
  std::vector<char> buffer(std::max<std::size_t>(width * n, 1));
  Handle type = string_type(width);
  if (n > 0) check(H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), name);
  std::vector<std::string> rows(n);
  for (std::size_t i = 0; i < n; ++i) {
    const char* row = buffer.data() + i * width;
    rows[i].assign(row, strnlen(row, width));
  }
  return rows;
}

herr_t collect_dataset(hid_t group, const char* name, const H5L_info_t*, void* data) {
  auto* visit = static_cast<DatasetVisit*>(data);
  const hid_t id = H5Dopen2(group, name, H5P_DEFAULT);
  if (id < 0) return 0;  // a group
  try {
    Handle ds(id, H5Dclose, name);
    {
      Handle type(H5Dget_type(ds), H5Tclose, name);
      if (H5Tget_class(type) == H5T_STRING) {
        (*visit->texts)[visit->prefix + "/" + name] = read_texts(ds, name);
        return 0;
      }
    }
    Handle space(H5Dget_space(ds), H5Sclose, name);
    const int rank = H5Sget_simple_extent_ndims(space);
    std::vector<hsize_t> dims(std::size_t(std::max(rank, 0)));
    if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    Dataset d;
    d.shape.assign(dims.begin(), dims.end());
    d.values = read_doubles(group, name);
    d.units = read_string(ds, true, "units");
    (*visit->out)[visit->prefix + "/" + name] = std::move(d);
  } catch (const std::exception& e) {  // none may cross H5Lvisit's C frames
    visit->error = e.what();
    return -1;
  }
  return 0;
}

herr_t collect_attribute(hid_t object, const char* name, const H5A_info_t*, void* data) {
  // No exception may cross H5Aiterate2's C frames.
  try {
    auto* out = static_cast<std::map<std::string, double>*>(data);
    Handle attr(H5Aopen(object, name, H5P_DEFAULT), H5Aclose, name);
    double v = 0.0;
    {  // one number: H5Aread would fill as many as the dataspace declares
      Handle space(H5Aget_space(attr), H5Sclose, name);
      Handle type(H5Aget_type(attr), H5Tclose, name);
      const H5T_class_t c = H5Tget_class(type);
      if (H5Sget_simple_extent_npoints(space) != 1 || (c != H5T_FLOAT && c != H5T_INTEGER)) return -1;
    }
    if (H5Aread(attr, H5T_NATIVE_DOUBLE, &v) < 0) return -1;
    (*out)[name] = v;
    return 0;
  } catch (const std::exception&) {
    return -1;
  }
}

void write_file(const std::string& path, const Archive& a) {
  // EXCL: never through a name planted beforehand (a symlink to a victim).
  Handle file(H5Fcreate(path.c_str(), H5F_ACC_EXCL, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
              "cannot create the file");
  const Provenance& p = a.provenance;
  write_string_attribute(file, "format", kFormat);
  write_number_attribute(file, "format_version", kFormatVersion);
  write_string_attribute(file, "engine_version", p.engine_version);
  write_string_attribute(file, "git_commit", p.git_commit);
  write_string_attribute(file, "created_utc", p.created_utc);
  write_string_attribute(file, "host", p.host);
  write_string_attribute(file, "command_line", p.command_line);
  {
    Handle g = create_group(file, "scenario");
    write_string_attribute(g, "path", p.scenario_path);
    write_string_dataset(g, "text", p.scenario_text);
  }
  {
    const TimeSeries& s = a.series;
    const hsize_t n = s.size();
    Handle g = create_group(file, "timeseries");
    write_doubles(g, "t", {n}, s.time, "s");
    write_doubles(g, "laser_position", {n, 2}, s.laser_position, "m");
    write_doubles(g, "laser_target", {n, 2}, s.laser_target, "m");
    write_doubles(g, "laser_power", {n}, s.laser_power, "W");
    write_doubles(g, "gantry_velocity", {n, 2}, s.gantry_velocity, "m/s");
    write_doubles(g, "gantry_current", {n, 2}, s.gantry_current, "A");
    write_doubles(g, "droplet_position", {n, 2}, s.droplet_position, "m");
    write_doubles(g, "droplet_velocity", {n, 2}, s.droplet_velocity, "m/s");
    write_doubles(g, "temperature", {n}, s.temperature, "K");
    write_doubles(g, "gradient", {n, 2}, s.gradient, "K/m");
  }
  {
    const Snapshots& s = a.snapshots;
    Handle g = create_group(file, "snapshots");
    const hsize_t nx = s.x.size(), ny = s.y.size(), m = s.time.size();
    write_doubles(g, "x", {nx}, s.x, "m");
    write_doubles(g, "y", {ny}, s.y, "m");
    write_doubles(g, "t", {m}, s.time, "s");
    write_doubles(g, "temperature", {m, ny, nx}, s.temperature, "K", {1, ny, nx});
  }
  {
    Handle g = create_group(file, "summary");
    for (const auto& [k, v] : a.summary) write_number_attribute(g, k, v);
  }
  for (const auto& [name, d] : a.datasets) write_dataset_at(file, name, d);
  for (const auto& [name, rows] : a.texts) write_texts_at(file, name, rows);
  check(H5Fflush(file, H5F_SCOPE_GLOBAL), "flush");
}

std::string timestamp_utc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

void TimeSeries::append(const solvers::PlantState& s) {
  auto push2 = [](std::vector<double>& v, const solvers::Vec2& x) {
    v.push_back(x.x());
    v.push_back(x.y());
  };
  time.push_back(s.time);
  push2(laser_position, s.gantry.position);
  push2(laser_target, s.laser_target);
  laser_power.push_back(s.laser_power);
  push2(gantry_velocity, s.gantry.velocity);
  push2(gantry_current, s.gantry.current);
  push2(droplet_position, s.droplet.position);
  push2(droplet_velocity, s.droplet.velocity);
  temperature.push_back(s.temperature);
  push2(gradient, s.gradient);
}

namespace {

// While an archive is written: a signal that would kill the process is noted
// and re-raised after the rename, so neither a half file nor an orphan
// .partial is left (kill -9 cannot be caught: remove_stale_partials).
std::atomic<int> g_held_signal{0};
extern "C" void hold_signal(int signal) { g_held_signal = signal; }

class SignalsHeld {
 public:
  SignalsHeld() {
    g_held_signal = 0;
    struct sigaction hold {};
    hold.sa_handler = hold_signal;
    sigemptyset(&hold.sa_mask);
    for (int i = 0; i < 3; ++i) sigaction(kSignals[i], &hold, &previous_[i]);
  }
  ~SignalsHeld() {
    for (int i = 0; i < 3; ++i) sigaction(kSignals[i], &previous_[i], nullptr);
    if (const int s = g_held_signal.exchange(0)) raise(s);  // as it would have been
  }

 private:
  static constexpr int kSignals[3] = {SIGINT, SIGTERM, SIGHUP};
  struct sigaction previous_[3] {};
};

}  // namespace

int remove_stale_partials(const std::string& path) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
  const std::string prefix = target.filename().string() + ".partial-";
  int removed = 0;
  DIR* dir = opendir(folder.c_str());
  if (!dir) return 0;
  while (const dirent* e = readdir(dir)) {
    const std::string name = e->d_name;
    if (name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string digits = name.substr(prefix.size());
    if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const pid_t pid = pid_t(std::stol(digits));
    if (pid == getpid() || (kill(pid, 0) == 0 || errno == EPERM)) continue;  // alive
    if (::unlink((folder / name).c_str()) == 0) ++removed;
  }
  closedir(dir);
  return removed;
}

bool check_output_path(const std::string& path, const std::vector<std::string>& inputs,
                       std::string* error) {
  namespace fs = std::filesystem;
  auto refuse = [&](const std::string& why) {
    *error = fmt::format("{}: {}", path, why);
    return false;
  };
  if (path.empty()) return refuse("the output path is empty");
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    if (S_ISLNK(st.st_mode)) {
      std::error_code ec;
      const fs::path to = fs::read_symlink(path, ec);
      return refuse(fmt::format("is a symbolic link (to {}); name the file itself, an archive "
                                "replaces what it writes to", ec ? "?" : to.string()));
    }
    if (S_ISDIR(st.st_mode)) return refuse("is a directory; name a file in it, e.g. " +
                                           (fs::path(path) / "run.h5").string());
    if (S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode))
      return refuse("is a device, not a regular file; an archive is written to a file");
    if (S_ISFIFO(st.st_mode)) return refuse("is a FIFO (named pipe), not a regular file");
    if (!S_ISREG(st.st_mode)) return refuse("is not a regular file");
    for (const std::string& input : inputs) {
      struct stat in {};
      if (!input.empty() && ::stat(input.c_str(), &in) == 0 && in.st_dev == st.st_dev &&
          in.st_ino == st.st_ino)
        return refuse(fmt::format("is the input {} itself; choose another output name", input));
    }
    if (::access(path.c_str(), W_OK) != 0) return refuse("exists and is not writable");
  } else if (errno != ENOENT) {
    return refuse(fmt::format("cannot be examined: {}", std::strerror(errno)));
  }
  const fs::path parent = fs::path(path).parent_path();
  const std::string folder = parent.empty() ? "." : parent.string();
  struct stat ps {};
  if (::stat(folder.c_str(), &ps) != 0 || !S_ISDIR(ps.st_mode))
    return refuse(fmt::format("the folder {} does not exist", folder));
  // The archive goes in by rename: the folder itself must take a new file.
  if (::access(folder.c_str(), W_OK | X_OK) != 0)
    return refuse(fmt::format("the folder {} is not writable", folder));
  // access() says yes to root and knows nothing of read-only mounts: try it.
  const std::string probe = fmt::format("{}.partial-{}", path, getpid());
  ::unlink(probe.c_str());  // ours by name: a dead process's, or a planted link
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0)
    return refuse(fmt::format("cannot create a file in {}: {}", folder, std::strerror(errno)));
  if (fd >= 0) {
    ::close(fd);
    ::unlink(probe.c_str());
  }
  return true;
}

bool write_archive(const std::string& path, const Archive& archive, std::string* error) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (!check_output_path(path, {}, error)) {
    *error = "cannot write the archive: " + *error;
    return false;
  }
  remove_stale_partials(path);
  const SignalsHeld held;
  const std::string temporary = fmt::format("{}.partial-{}", path, getpid());
  // A file by our pid's name is a dead process's (this one has written none):
  // unlink removes the name itself, also when it is a symlink.
  ::unlink(temporary.c_str());
  try {
    write_file(temporary, archive);
    // The bytes must be on disk before the rename makes them the archive.
    const int fd = ::open(temporary.c_str(), O_RDONLY);
    if (fd < 0 || ::fsync(fd) != 0) {
      if (fd >= 0) ::close(fd);
      throw H5Failure("cannot sync the temporary file");
    }
    ::close(fd);
    if (std::rename(temporary.c_str(), path.c_str()) != 0)
      throw H5Failure("cannot rename the temporary file into place");
  } catch (const std::exception& e) {  // H5Failure, bad_alloc, ...: nothing left behind
    std::remove(temporary.c_str());
    *error = fmt::format("{}: cannot write the archive: {}", path, e.what());
    return false;
  }
  return true;
}

bool read_archive(const std::string& path, Archive* archive, std::string* error) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  try {
    {
      struct stat st {};
      if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
        throw H5Failure("not a regular file (or missing)");
      t_bytes_left = 1032.0 * double(st.st_size) + 65536.0;
    }
    if (H5Fis_hdf5(path.c_str()) <= 0) throw H5Failure("not an HDF5 file (or missing)");
    Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "cannot open");
    if (read_string(file, true, "format") != kFormat) throw H5Failure("not a marangoni archive");
    Archive a;
    Provenance& p = a.provenance;
    p.engine_version = read_string(file, true, "engine_version");
    p.git_commit = read_string(file, true, "git_commit");
    p.created_utc = read_string(file, true, "created_utc");
    p.host = read_string(file, true, "host");
    p.command_line = read_string(file, true, "command_line");
    {
      Handle g(H5Gopen2(file, "scenario", H5P_DEFAULT), H5Gclose, "group /scenario");
      p.scenario_path = read_string(g, true, "path");
      p.scenario_text = read_string(g, false, "text");
    }
    {
      Handle g(H5Gopen2(file, "timeseries", H5P_DEFAULT), H5Gclose, "group /timeseries");
      TimeSeries& s = a.series;
      s.time = read_doubles(g, "t");
      s.laser_position = read_doubles(g, "laser_position");
      s.laser_target = read_doubles(g, "laser_target");
      s.laser_power = read_doubles(g, "laser_power");
      s.gantry_velocity = read_doubles(g, "gantry_velocity");
      s.gantry_current = read_doubles(g, "gantry_current");
      s.droplet_position = read_doubles(g, "droplet_position");
      s.droplet_velocity = read_doubles(g, "droplet_velocity");
      s.temperature = read_doubles(g, "temperature");
      s.gradient = read_doubles(g, "gradient");
    }
    {
      Handle g(H5Gopen2(file, "snapshots", H5P_DEFAULT), H5Gclose, "group /snapshots");
      a.snapshots.x = read_doubles(g, "x");
      a.snapshots.y = read_doubles(g, "y");
      a.snapshots.time = read_doubles(g, "t");
      a.snapshots.temperature = read_doubles(g, "temperature");
    }
    {
      Handle g(H5Gopen2(file, "summary", H5P_DEFAULT), H5Gclose, "group /summary");
      hsize_t index = 0;
      check(H5Aiterate2(g, H5_INDEX_NAME, H5_ITER_INC, &index, collect_attribute, &a.summary),
            "summary attributes");
    }
    for (const char* top : kDatasetGroups) {
      if (H5Lexists(file, top, H5P_DEFAULT) <= 0) continue;
      Handle g(H5Gopen2(file, top, H5P_DEFAULT), H5Gclose, std::string("group /") + top);
      DatasetVisit visit{top, &a.datasets, &a.texts, {}};
      if (H5Lvisit(g, H5_INDEX_NAME, H5_ITER_INC, collect_dataset, &visit) < 0)
        throw H5Failure("datasets under /" + std::string(top) + ": " + visit.error);
    }
    *archive = std::move(a);
  } catch (const H5Failure& e) {
    *error = fmt::format("{}: cannot read the archive: {}", path, e.what());
    return false;
  } catch (const std::exception& e) {  // bad_alloc, length_error: a corrupt size
    *error = fmt::format("{}: cannot read the archive: {}", path, e.what());
    return false;
  }
  return true;
}

bool dataset_allows_nan(const std::string& name) {
  for (const char* n : {"estimation/measured", "estimation/innovation", "estimation/innovation_covariance",
                        "estimation/nis", "estimation/gantry/innovation", "estimation/gantry/innovation_covariance",
                        "estimation/gantry/nis", "estimation/liquid/measured", "estimation/liquid/innovation",
                        "estimation/liquid/innovation_covariance", "estimation/liquid/nis", "hw/frames/measured",
                        "hw/frames/truth", "hw/frames/nis"})
    if (name == n) return true;
  // Identification: frames without a droplet, and what the model leaves
  // undefined there (or everywhere, where its state stopped being finite).
  if (name.rfind("identification/", 0) == 0) {
    for (const char* n : {"/measured", "/predicted", "/point_mass", "/distance", "/measured_distance",
                          "/position_error", "/distance_error"}) {
      const std::string suffix(n);
      if (name.size() >= suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0)
        return true;
    }
  }
  return false;
}

bool validate_archive(const Archive& a, std::string* error) {
  auto fail = [error](const std::string& what) {
    *error = what;
    return false;
  };
  auto finite = [](const std::vector<double>& v) {
    for (double x : v)
      if (!std::isfinite(x)) return false;
    return true;
  };
  const TimeSeries& s = a.series;
  const std::size_t n = s.time.size();
  if (n == 0) return fail("/timeseries/t is empty");
  const std::pair<const char*, const std::vector<double>*> series[] = {
      {"t", &s.time},
      {"laser_power", &s.laser_power},
      {"temperature", &s.temperature},
      {"laser_position", &s.laser_position},
      {"laser_target", &s.laser_target},
      {"gantry_velocity", &s.gantry_velocity},
      {"gantry_current", &s.gantry_current},
      {"droplet_position", &s.droplet_position},
      {"droplet_velocity", &s.droplet_velocity},
      {"gradient", &s.gradient}};
  for (std::size_t i = 0; i < std::size(series); ++i) {
    const auto& [name, v] = series[i];
    const std::size_t want = i < 3 ? n : 2 * n;
    if (v->size() != want)
      return fail(fmt::format("/timeseries/{} has {} values; /timeseries/t has {} rows, so {} are "
                              "expected", name, v->size(), n, want));
    if (!finite(*v)) return fail(fmt::format("/timeseries/{} holds NaN or infinite values", name));
  }
  for (std::size_t i = 1; i < n; ++i)
    if (s.time[i] < s.time[i - 1]) return fail(fmt::format("/timeseries/t decreases at row {}", i + 1));
  const Snapshots& f = a.snapshots;
  if (double(f.temperature.size()) != double(f.time.size()) * double(f.x.size()) * double(f.y.size()))
    return fail(fmt::format("/snapshots/temperature has {} values, not M x ny x nx = {} x {} x {}",
                            f.temperature.size(), f.time.size(), f.y.size(), f.x.size()));
  if (!f.time.empty() && (f.x.size() < 2 || f.y.size() < 2))
    return fail("/snapshots/x and /snapshots/y need at least two points each");
  for (const auto* v : {&f.x, &f.y, &f.time, &f.temperature})
    if (!finite(*v)) return fail("/snapshots holds NaN or infinite values");
  for (const auto& [name, d] : a.datasets) {
    double count = 1.0;  // in double: a wrapped size_t product could match
    for (std::size_t k : d.shape) count *= double(k);
    if (d.shape.empty() || count != double(d.values.size()))
      return fail(fmt::format("/{} has {} values for its shape", name, d.values.size()));
    const bool ok = dataset_allows_nan(name)
                        ? std::none_of(d.values.begin(), d.values.end(), [](double x) { return std::isinf(x); })
                        : finite(d.values);
    if (!ok) return fail(fmt::format("/{} holds NaN or infinite values", name));
  }
  const bool mpc = std::any_of(a.datasets.begin(), a.datasets.end(),
                               [](const auto& d) { return d.first.rfind("mpc/", 0) == 0; });
  if (mpc) {
    auto need = [&](const std::string& name, std::size_t rows, std::size_t cols) -> const char* {
      const auto it = a.datasets.find(name);
      if (it == a.datasets.end()) return "is missing";
      const auto& shape = it->second.shape;
      if (shape[0] != rows && rows != std::size_t(-1)) return "has the wrong number of rows";
      if (shape.size() != (cols ? 2u : 1u) || (cols > 0 && shape[1] != cols))
        return "has the wrong number of columns";
      return nullptr;
    };
    const std::size_t k = a.datasets.count("mpc/solves/t") ? a.datasets.at("mpc/solves/t").shape[0] : 0;
    const std::tuple<const char*, std::size_t, std::size_t> required[] = {
        {"mpc/path", std::size_t(-1), 2}, {"mpc/s", n, 0}, {"mpc/n", n, 0},
        {"mpc/solves/t", k, 0}, {"mpc/solves/laser", k, 2}, {"mpc/solves/lower", k, 2},
        {"mpc/solves/upper", k, 2}, {"mpc/solves/wall_time", k, 0}, {"mpc/solves/evaluations", k, 0},
        {"mpc/solves/fitted", k, 0}};
    for (const auto& [name, rows, cols] : required)
      if (const char* why = need(name, rows, cols))
        return fail(fmt::format("/{} {} (an /mpc archive needs it, {} rows)", name, why,
                                rows == std::size_t(-1) ? std::string("any") : std::to_string(rows)));
  }
  return true;
}

Provenance current_provenance(const std::string& scenario_path, const std::string& scenario_text,
                              const std::string& command_line) {
  Provenance p;
  p.engine_version = MARANGONI_VERSION;
  p.git_commit = internal::git_commit();
  p.scenario_path = scenario_path;
  p.scenario_text = scenario_text;
  p.command_line = command_line;
  p.created_utc = timestamp_utc();
  char host[256] = {0};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  p.host = host;
  return p;
}

}  // namespace marangoni::io

#include "marangoni/io/csv.h"

#include <fmt/format.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstring>

namespace marangoni::io {
namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r") - b + 1);
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const auto comma = line.find(',', start);
    out.push_back(trim(line.substr(start, comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

bool for_each_csv_row(const std::string& path, const std::string& text, CsvError* error,
                      const std::function<bool(int line, const std::vector<std::string>& cells)>& row,
                      int* last_line) {
  int line_no = 0;
  for (std::size_t at = 0; at < text.size();) {
    const std::size_t line_end = std::min(text.find('\n', at), text.size());
    const std::string raw = text.substr(at, std::min(line_end - at, kMaxCsvLine + 1));
    at = line_end + 1;
    ++line_no;
    *last_line = line_no;
    if (raw.size() > kMaxCsvLine) {
      *error = {path, line_no, "", fmt::format("the line is longer than {} characters", kMaxCsvLine)};
      return false;
    }
    if (raw.find('\0') != std::string::npos) {
      *error = {path, line_no, "", "the line holds a NUL byte: not a text CSV file"};
      return false;
    }
    const std::string line = trim(raw);
    if (line.empty() || line[0] == '#') continue;
    if (!row(line_no, split(line))) return false;
  }
  return true;
}

bool read_input_file(const std::string& path, std::size_t max_bytes, std::string* text,
                     std::string* error) {
  // O_NONBLOCK: opening a FIFO must not wait for a writer; fstat then refuses it.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    *error = fmt::format("cannot open: {}", std::strerror(errno));
    return false;
  }
  struct stat st {};
  std::string out;
  bool ok = ::fstat(fd, &st) == 0;
  if (!ok) {
    *error = fmt::format("cannot stat: {}", std::strerror(errno));
  } else if (!S_ISREG(st.st_mode)) {
    ok = false;
    *error = S_ISDIR(st.st_mode)    ? "is a directory, not a file"
             : S_ISFIFO(st.st_mode) ? "is a FIFO (named pipe), not a regular file"
             : S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode) ? "is a device, not a regular file"
                                                         : "is not a regular file";
  } else if (std::size_t(st.st_size) > max_bytes) {
    ok = false;
    *error = fmt::format("has {} bytes; at most {} are read", st.st_size, max_bytes);
  } else {
    out.resize(std::size_t(st.st_size));
    std::size_t got = 0;
    while (ok && got < out.size()) {
      const ssize_t r = ::read(fd, out.data() + got, out.size() - got);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        ok = false;
        *error = r < 0 ? fmt::format("cannot read: {}", std::strerror(errno))
                       : std::string("changed size while being read");
      } else {
        got += std::size_t(r);
      }
    }
  }
  ::close(fd);
  if (ok) *text = std::move(out);
  return ok;
}

std::string CsvError::what() const {
  std::string out = file;
  if (line > 0) out += fmt::format(":{}", line);
  if (!column.empty()) out += ": column '" + column + "'";
  return out + ": " + message;
}

bool read_numeric_csv(const std::string& path, const std::vector<std::string>& columns,
                      const std::vector<std::string>& units, std::vector<std::vector<double>>* rows,
                      CsvError* error, std::vector<int>* lines) {
  std::string text, why;
  if (!read_input_file(path, kMaxCsvBytes, &text, &why)) {
    *error = {path, 0, "", "the CSV file " + why};
    return false;
  }
  std::string header, with_units;
  for (std::size_t c = 0; c < columns.size(); ++c) {
    header += (c ? "," : "") + columns[c];
    with_units += (c ? ", " : "") + units[c];
  }
  std::vector<std::vector<double>> out;
  int line_no = 0;
  bool header_seen = false;
  const bool walked = for_each_csv_row(path, text, error, [&](int line, const std::vector<std::string>& cells) {
    if (!header_seen) {
      if (cells != columns) {
        *error = {path, line, "", fmt::format("the header must be exactly: {} ({})", header, with_units)};
        return false;
      }
      header_seen = true;
      return true;
    }
    if (cells.size() != columns.size()) {
      *error = {path, line, "",
                fmt::format("expected {} values ({}), found {}", columns.size(), header, cells.size())};
      return false;
    }
    std::vector<double> v(columns.size());
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const std::string& cell = cells[c];
      const auto [end, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v[c]);
      if (ec != std::errc() || end != cell.data() + cell.size() || !std::isfinite(v[c])) {
        *error = {path, line, columns[c], fmt::format("'{}' is not a finite number ({})", cell, units[c])};
        return false;
      }
    }
    out.push_back(std::move(v));
    if (lines) lines->push_back(line);
    return true;
  }, &line_no);
  if (!walked) return false;
  if (!header_seen || out.size() < 2) {
    *error = {path, line_no, "", fmt::format("needs the header {} and at least two rows", header)};
    return false;
  }
  *rows = std::move(out);
  return true;
}

bool read_laser_csv(const std::string& path, std::vector<mpc::LaserSample>* samples,
                    CsvError* error) {
  std::vector<std::vector<double>> rows;
  std::vector<int> lines;
  if (!read_numeric_csv(path, {"t", "x", "y", "power"}, {"s", "m", "m", "W"}, &rows, error, &lines))
    return false;
  std::vector<mpc::LaserSample> out;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& v = rows[i];
    if (v[3] < 0.0) {
      *error = {path, lines[i], "power", fmt::format("{} W is negative: must be >= 0", v[3])};
      return false;
    }
    if (!out.empty() && !(v[0] > out.back().time)) {
      *error = {path, lines[i], "t",
                fmt::format("{} s does not come after the previous row's {} s: times must "
                            "strictly increase", v[0], out.back().time)};
      return false;
    }
    out.push_back({v[0], {v[1], v[2]}, v[3]});
  }
  *samples = std::move(out);
  return true;
}

}  // namespace marangoni::io

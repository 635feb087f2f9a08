#include "marangoni/io/csv.h"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <fstream>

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

std::string CsvError::what() const {
  std::string out = file;
  if (line > 0) out += fmt::format(":{}", line);
  if (!column.empty()) out += ": column '" + column + "'";
  return out + ": " + message;
}

bool read_laser_csv(const std::string& path, std::vector<mpc::LaserSample>* samples,
                    CsvError* error) {
  static const char* kColumns[] = {"t", "x", "y", "power"};
  static const char* kUnits[] = {"s", "m", "m", "W"};
  std::ifstream in(path);
  if (!in) {
    *error = {path, 0, "", "cannot open the CSV file"};
    return false;
  }
  std::vector<mpc::LaserSample> rows;
  std::string raw;
  int line_no = 0;
  bool header_seen = false;
  while (std::getline(in, raw)) {
    ++line_no;
    const std::string line = trim(raw);
    if (line.empty() || line[0] == '#') continue;
    const auto cells = split(line);
    if (!header_seen) {
      if (cells.size() != 4 || cells[0] != "t" || cells[1] != "x" || cells[2] != "y" ||
          cells[3] != "power") {
        *error = {path, line_no, "", "the header must be exactly: t,x,y,power (s, m, m, W)"};
        return false;
      }
      header_seen = true;
      continue;
    }
    if (cells.size() != 4) {
      *error = {path, line_no, "", fmt::format("expected 4 values (t,x,y,power), found {}", cells.size())};
      return false;
    }
    double v[4];
    for (int c = 0; c < 4; ++c) {
      const std::string& cell = cells[std::size_t(c)];
      const auto [end, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v[c]);
      if (ec != std::errc() || end != cell.data() + cell.size() || !std::isfinite(v[c])) {
        *error = {path, line_no, kColumns[c],
                  fmt::format("'{}' is not a finite number ({})", cell, kUnits[c])};
        return false;
      }
    }
    if (v[3] < 0.0) {
      *error = {path, line_no, "power", fmt::format("{} W is negative: must be >= 0", v[3])};
      return false;
    }
    if (!rows.empty() && !(v[0] > rows.back().time)) {
      *error = {path, line_no, "t",
                fmt::format("{} s does not come after the previous row's {} s: times must "
                            "strictly increase", v[0], rows.back().time)};
      return false;
    }
    rows.push_back({v[0], {v[1], v[2]}, v[3]});
  }
  if (!header_seen || rows.size() < 2) {
    *error = {path, line_no, "", "needs the header t,x,y,power and at least two rows"};
    return false;
  }
  *samples = std::move(rows);
  return true;
}

}  // namespace marangoni::io

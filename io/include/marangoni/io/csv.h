// CSV files: a header line of column names, then rows of numbers; '#' starts
// a comment line. Laser programs: "t,x,y,power" (s, m, m, W), times strictly
// increase. Reference paths: "x,y" (m).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "marangoni/mpc/laser_program.h"

namespace marangoni::io {

// Reads an input file whole: refused unless it is a regular file (after
// symlinks) of at most max_bytes, so that /dev/zero, a FIFO or a directory
// can neither hang nor exhaust memory. On failure *error says why.
bool read_input_file(const std::string& path, std::size_t max_bytes, std::string* text,
                     std::string* error);

// Limits of a CSV input (README "Scenario format").
inline constexpr std::size_t kMaxCsvBytes = 256u << 20;  // 256 MiB
inline constexpr std::size_t kMaxCsvLine = 4096;         // characters per line

struct CsvError {
  std::string file;
  int line = 0;
  std::string column;
  std::string message;
  std::string what() const;
};

// The rows of a CSV text: every line is checked (at most kMaxCsvLine
// characters, no NUL byte), blank and '#' lines are skipped, and the rest is
// split at commas with each cell trimmed of blanks. `row(line, cells)` is
// called for each and returns false to stop (having set *error). Returns false
// at the first refusal; *last_line gets the number of the last line read.
bool for_each_csv_row(const std::string& path, const std::string& text, CsvError* error,
                      const std::function<bool(int line, const std::vector<std::string>& cells)>& row,
                      int* last_line);

// Any CSV of numbers with exactly this header; at least two rows. `lines`
// (optional) gets each row's line number.
bool read_numeric_csv(const std::string& path, const std::vector<std::string>& columns,
                      const std::vector<std::string>& units, std::vector<std::vector<double>>* rows,
                      CsvError* error, std::vector<int>* lines = nullptr);

bool read_laser_csv(const std::string& path, std::vector<mpc::LaserSample>* samples,
                    CsvError* error);

}  // namespace marangoni::io

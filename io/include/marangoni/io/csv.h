// CSV laser programs: a header line "t,x,y,power" (s, m, m, W), then one row
// per sample; '#' starts a comment line. Times strictly increase.
#pragma once

#include <string>
#include <vector>

#include "marangoni/mpc/laser_program.h"

namespace marangoni::io {

struct CsvError {
  std::string file;
  int line = 0;
  std::string column;
  std::string message;
  std::string what() const;
};

bool read_laser_csv(const std::string& path, std::vector<mpc::LaserSample>* samples,
                    CsvError* error);

}  // namespace marangoni::io

#include "marangoni/hw/protocol.h"

#include <fmt/format.h>

#include <cstdlib>
#include <cstring>
#include <map>
#include <sstream>
#include <vector>

namespace marangoni::hw {
namespace {

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(s);
  while (std::getline(in, item, sep)) out.push_back(item);
  return out;
}

bool parse_triple(const std::string& s, Eigen::Vector3d* v) {
  const auto parts = split(s, ',');
  if (parts.size() < 2) return false;
  for (std::size_t i = 0; i < 3; ++i) {
    if (i >= parts.size()) {
      (*v)[Eigen::Index(i)] = 0.0;
      continue;
    }
    char* end = nullptr;
    (*v)[Eigen::Index(i)] = std::strtod(parts[i].c_str(), &end);
    if (end == parts[i].c_str()) return false;
  }
  return true;
}

}  // namespace

bool parse_grbl_status(const std::string& line, GrblStatus* out, const Eigen::Vector3d& last_wco) {
  if (line.size() < 3 || line.front() != '<' || line.back() != '>') return false;
  const auto fields = split(line.substr(1, line.size() - 2), '|');
  if (fields.empty() || fields[0].empty()) return false;
  GrblStatus s;
  s.state = fields[0];
  bool have_position = false, work_position = false;
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();
  for (std::size_t i = 1; i < fields.size(); ++i) {
    const std::string& f = fields[i];
    const auto colon = f.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = f.substr(0, colon), value = f.substr(colon + 1);
    if (key == "MPos" || key == "WPos") {
      if (!parse_triple(value, &pos)) return false;
      have_position = true;
      work_position = key == "WPos";
    } else if (key == "WCO") {
      if (!parse_triple(value, &s.work_offset)) return false;
      s.has_work_offset = true;
    } else if (key == "Bf") {
      const auto p = split(value, ',');
      if (p.size() != 2) return false;
      s.planner_free = std::atoi(p[0].c_str());
      s.rx_free = std::atoi(p[1].c_str());
    } else if (key == "FS" || key == "F") {
      const auto p = split(value, ',');
      s.feed = std::atof(p[0].c_str());
      if (p.size() > 1) s.spindle = std::atof(p[1].c_str());
    } else if (key == "Pn") {
      s.pins = value;
    }
  }
  if (!have_position) return false;
  // WPos = MPos - WCO.
  s.machine = work_position ? Eigen::Vector3d(pos + (s.has_work_offset ? s.work_offset : last_wco)) : pos;
  *out = s;
  return true;
}

// report.h of GRBL 1.1h (the wiki's "Error Codes" table, shortened).
std::string grbl_error_text(int code) {
  static const std::map<int, const char*> kText = {
      {1, "G-code words consist of a letter and a value. Letter was not found."},
      {2, "Numeric value format is not valid or missing an expected value."},
      {3, "Grbl '$' system command was not recognized or supported."},
      {4, "Negative value received for an expected positive value."},
      {5, "Homing cycle is not enabled via settings ($22)."},
      {6, "Minimum step pulse time must be greater than 3 us."},
      {7, "EEPROM read failed. Reset and restored to default values."},
      {8, "Grbl '$' command cannot be used unless Grbl is IDLE."},
      {9, "G-code locked out during alarm or jog state."},
      {10, "Soft limits cannot be enabled without homing also enabled."},
      {11, "Max characters per line exceeded. Line was not processed and executed."},
      {12, "Grbl '$' setting value exceeds the maximum step rate supported."},
      {13, "Safety door detected as opened and door state initiated."},
      {14, "Build info or startup line exceeded EEPROM line length limit."},
      {15, "Jog target exceeds machine travel. Command ignored."},
      {16, "Jog command with no '=' or contains prohibited g-code."},
      {17, "Laser mode requires PWM output."},
      {20, "Unsupported or invalid g-code command found in block."},
      {21, "More than one g-code command from same modal group found in block."},
      {22, "Feed rate has not yet been set or is undefined."},
      {23, "G-code command in block requires an integer value."},
      {24, "Two G-code commands that both require the use of the XYZ axis words were detected in the block."},
      {25, "A G-code word was repeated in the block."},
      {26, "A G-code command implicitly or explicitly requires XYZ axis words in the block, but none were detected."},
      {27, "N line number value is not within the valid range of 1 - 9,999,999."},
      {28, "A G-code command was sent, but is missing some required P or L value words in the line."},
      {29, "Grbl supports six work coordinate systems G54-G59. G59.1, G59.2, and G59.3 are not supported."},
      {30, "The G53 G-code command requires either a G0 seek or G1 feed motion mode to be active."},
      {31, "There are unused axis words in the block and G80 motion mode cancel is active."},
      {32, "A G2 or G3 arc was commanded but there are no XYZ axis words in the selected plane to trace the arc."},
      {33, "The motion command has an invalid target."},
      {34, "Arc radius error."},
      {35, "A G2 or G3 arc, traced with the offset definition, is missing the IJK offset word in the selected plane."},
      {36, "There are unused, leftover G-code words that aren't used by any command in the block."},
      {37, "The G43.1 dynamic tool length offset command cannot apply an offset to an axis other than its configured axis."},
      {38, "Tool number greater than max supported value."},
  };
  const auto it = kText.find(code);
  return it == kText.end() ? "not a GRBL 1.1 error code" : it->second;
}

std::string grbl_alarm_text(int code) {
  static const std::map<int, const char*> kText = {
      {1, "Hard limit triggered. Machine position is likely lost due to sudden and immediate halt."},
      {2, "G-code motion target exceeds machine travel. Machine position safely retained."},
      {3, "Reset while in motion. Grbl cannot guarantee position."},
      {4, "Probe fail. The probe is not in the expected initial state before starting probe cycle."},
      {5, "Probe fail. Probe did not contact the workpiece within the programmed travel."},
      {6, "Homing fail. Reset during active homing cycle."},
      {7, "Homing fail. Safety door was opened during active homing cycle."},
      {8, "Homing fail. Cycle failed to clear limit switch when pulling off."},
      {9, "Homing fail. Could not find limit switch within search distance."},
      {10, "Homing fail. On dual axis machines, could not find the second limit switch for self-squaring."},
  };
  const auto it = kText.find(code);
  return it == kText.end() ? "not a GRBL 1.1 alarm code" : it->second;
}

int marlin_checksum(const std::string& text) {
  int cs = 0;
  for (unsigned char c : text) cs ^= c;
  return cs & 0xff;
}

std::string marlin_line(long number, const std::string& command) {
  std::string line = fmt::format("N{} {}", number, command);
  const int checksum = marlin_checksum(line);
  line += fmt::format("*{}", checksum);
  return line;
}

bool parse_marlin_line(const std::string& line, long* number, std::string* command, int* checksum) {
  if (line.size() < 4 || line[0] != 'N') return false;
  const auto star = line.rfind('*');
  const auto space = line.find(' ');
  if (star == std::string::npos || space == std::string::npos || space > star) return false;
  char* end = nullptr;
  *number = std::strtol(line.c_str() + 1, &end, 10);
  if (end != line.c_str() + space) return false;
  *command = line.substr(space + 1, star - space - 1);
  const std::string cs = line.substr(star + 1);
  if (cs.empty()) return false;
  *checksum = std::atoi(cs.c_str());
  return true;
}

bool parse_marlin_m114(const std::string& line, Eigen::Vector3d* count) {
  const auto at = line.find("Count");
  if (at == std::string::npos) return false;
  const std::string rest = line.substr(at + 5);
  const char* axes[3] = {"X:", "Y:", "Z:"};
  for (int i = 0; i < 3; ++i) {
    const auto p = rest.find(axes[i]);
    if (p == std::string::npos) return false;
    char* end = nullptr;
    const char* start = rest.c_str() + p + 2;
    (*count)[i] = std::strtod(start, &end);
    if (end == start) return false;
  }
  return true;
}

long parse_marlin_resend(const std::string& line) {
  if (line.rfind("Resend:", 0) == 0) return std::atol(line.c_str() + 7);
  if (line.rfind("rs ", 0) == 0) return std::atol(line.c_str() + 3);
  return -1;
}

}  // namespace marangoni::hw

// Pure parsers and formatters of the two protocols (no I/O): what the
// drivers and the emulators share, tested against the protocols'
// documentation transcripts.
#pragma once

#include <string>

#include "marangoni/solvers/types.h"

namespace marangoni::hw {

// The index of a controller axis letter in a position triple (X 0, Y 1, Z 2).
inline int axis_index(char axis) { return axis == 'X' ? 0 : axis == 'Y' ? 1 : 2; }

// GRBL 1.1 status report, e.g. "<Idle|MPos:10.000,5.000,0.000|Bf:15,128|FS:0,0>"
// or "<Jog|WPos:1.000,2.000,0.000|Bf:14,120|FS:600,0|WCO:0.000,0.000,0.000>".
struct GrblStatus {
  std::string state;               // Idle, Run, Hold:0, Jog, Alarm, Door:1, Check, Home, Sleep
  Eigen::Vector3d machine = Eigen::Vector3d::Zero();  // MPos (or WPos + WCO), mm
  bool has_work_offset = false;
  Eigen::Vector3d work_offset = Eigen::Vector3d::Zero();  // WCO, mm
  int planner_free = -1, rx_free = -1;  // Bf
  double feed = 0.0, spindle = 0.0;     // FS (mm/min, S)
  std::string pins;                     // Pn
};
// WPos reports need the last WCO: pass it in `last_work_offset`.
bool parse_grbl_status(const std::string& line, GrblStatus* out,
                       const Eigen::Vector3d& last_work_offset = Eigen::Vector3d::Zero());
std::string grbl_error_text(int code);  // error:N
std::string grbl_alarm_text(int code);  // ALARM:N

// Marlin: "N<n> <command>*<checksum>", the checksum the XOR of every byte before '*'.
int marlin_checksum(const std::string& text);
std::string marlin_line(long number, const std::string& command);
// Splits "N12 G1 X3*45" into its number, command and checksum; false when malformed.
bool parse_marlin_line(const std::string& line, long* number, std::string* command, int* checksum);
// M114 "X:10.00 Y:0.00 Z:5.00 E:0.00 Count X: 10.00 Y:0.00 Z:5.00": the Count fields
// (the steppers' position, mm in Marlin 1.0); false without them.
bool parse_marlin_m114(const std::string& line, Eigen::Vector3d* count);
// "Resend: 12" or "rs 12" -> 12, else -1.
long parse_marlin_resend(const std::string& line);

}  // namespace marangoni::hw

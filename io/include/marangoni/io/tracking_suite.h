// The path suite (README "Path following"): one closed-loop run of a scenario's
// MPC per path case of mpc/path_library.h, on the scenario's own thermal model,
// with or without a controller model that differs from the plant and a noisy
// camera; the tracking figures of each run, computed on the truth.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "marangoni/io/scenario.h"
#include "marangoni/mpc/path_library.h"

namespace marangoni::io {

struct TrackingCondition {
  std::string name = "nominal";
  // The controller's model over the plant: c_D, b_D and r_L factors (1: the plant).
  double drag_scale = 1.0, gain_scale = 1.0, radius_scale = 1.0;
  double position_noise = 0.0;  // sigma of the measured position, m
  std::uint64_t seed = 1;
};

// The thermal model as the suite's JSON lines and reports name it: "pulse sum",
// "spectral", "modal", "fe", or on a disc or mesh "fe (local forecast)" /
// "fe (cholmod forecast)" (thermal.forecast).
std::string thermal_model_label(const Scenario& s);

// The smallest box the suite is sized for (mpc/path_library.h: the seed's
// 16 x 12 mm dish; in a smaller box a path may not fit).
inline constexpr double kSuiteBoxWidth = 16e-3, kSuiteBoxHeight = 12e-3;  // m

// The box (m) mpc::path_suite places the paths in, for scenario `s`: `box` when
// given, else the rectangle domain itself. A disc or mesh domain has no box of
// its own (its bounding box is the whole dish, mostly far from the droplet and
// the fine mesh), so there `box` is required. `box` must be at least
// kSuiteBoxWidth x kSuiteBoxHeight and lie in the domain (every point of a
// 0.25 mm grid over it in_domain). False and `error` otherwise.
bool suite_box(const Scenario& s, const std::optional<solvers::Box>& box, solvers::Box* out, std::string* error);
// "xmin,ymin,xmax,ymax" in mm (four finite numbers, xmin < xmax, ymin < ymax)
// -> the box in m; false and `error` on anything else.
bool parse_box_mm(std::string_view text, solvers::Box* out, std::string* error);

// The suite's two conditions: the model is the plant; or it is off by 20 % in
// b_D, c_D and r_L (the plant pushes 25 % harder, brakes 17 % less and heats a
// 17 % narrower spot than the model thinks) and the camera has sigma = 0.05 mm.
std::vector<TrackingCondition> tracking_conditions();

struct TrackingCaseResult {
  std::string name, path_class, condition;
  bool reached_end = false;   // the droplet's tracked progress reached the path's length
  bool left_dish = false;
  bool lost = false;          // |n| > mpc.corridor after the approach
  double max_abs_n = 0.0;     // m, after the approach
  bool approached = false;    // |n| <= corridor held once
  double approach_s = 0.0;    // m, the abscissa then
  double start_offset = 0.0;  // m, |n| at the start
  double time = 0.0;          // s simulated (to the end when reached)
  double mean_speed = 0.0;    // m/s along the path
  int solves = 0;
  double fitted_fraction = 0.0;    // solves within T_MPC
  double deadline_fraction = 0.0;  // solves the deadline stopped
  double median_solve = 0.0, max_solve = 0.0;  // s
  double wall_time = 0.0;     // s
  int threads = 1;            // prediction threads of the last solve
  // Passed: reached the end, never left the dish, max |n| <= 1 mm after the
  // approach, and (an off-path start) the approach over within 3 mm of path.
  bool passed() const;
};

// `base` must have [mpc]; its path and droplet start are replaced by the case's,
// the laser starts dark on the droplet, and the run lasts until the end of the
// path or `time_limit` seconds.
TrackingCaseResult run_tracking_case(const Scenario& base, const mpc::PathCase& path_case,
                                     const TrackingCondition& condition, double time_limit);
// The scenario run_tracking_case runs (for `marangoni mpc` and its archive and plots).
Scenario tracking_case_scenario(const Scenario& base, const mpc::PathCase& path_case,
                                const TrackingCondition& condition, double time_limit);

}  // namespace marangoni::io

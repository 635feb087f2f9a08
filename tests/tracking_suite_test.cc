// The path suite in closed loop (README "Path following"): one case of every
// path class, and the off-path starts, on the pulse-sum and spectral base
// scenarios, with the controller's model equal to the plant and with it off by
// 20 % in b_D, c_D and r_L behind a camera of sigma = 0.05 mm. Checked on the
// truth: the droplet reaches the path's end without leaving the dish, max |n|
// <= 1 mm after the approach (the seed's bound), an off-path start rejoins
// within the first 3 mm of path. No wall-clock deadline (reproducible runs);
// the full suite with the deadline is `./run bench` (results/tracking.md).
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <string>
#include <tuple>

#include "marangoni/io/scenario.h"
#include "marangoni/io/tracking_suite.h"
#include "marangoni/mpc/path_library.h"

namespace marangoni::io {
namespace {

const std::vector<std::string> kCases = {
    "s_curve", "s_curve_offset_+1.00mm", "circle_r4mm", "circle_r4mm_offset_+2.00mm",
    "circle_arc_330deg_r4mm", "lissajous", "corner_90_sharp", "corner_150_fillet_2mm",
    "line_near_wall", "spiral_inward", "random_smooth_2469588189546311528"};

class Suite : public ::testing::TestWithParam<std::tuple<std::string, int, std::string>> {};

TEST_P(Suite, ReachesTheEndWithinTheCorridor) {
  const auto& [file, condition, name] = GetParam();
  Scenario base;
  ScenarioError error;
  ASSERT_TRUE(load_scenario(std::string(MARANGONI_SOURCE_DIR) + "/scenarios/" + file, &base, &error))
      << error.what();
  base.mpc.deadline = 0.0;  // reproducible: the evaluation budget bounds each solve
  base.mpc.threads = 1;
  const auto suite = mpc::path_suite(base.domain, 1);
  const auto it = std::find_if(suite.begin(), suite.end(), [&](const mpc::PathCase& c) { return c.name == name; });
  ASSERT_NE(it, suite.end()) << name;
  const TrackingCondition cond = tracking_conditions().at(std::size_t(condition));
  const TrackingCaseResult r = run_tracking_case(base, *it, cond, 40.0);
  EXPECT_TRUE(r.reached_end) << "progress stopped; t = " << r.time << " s";
  EXPECT_FALSE(r.left_dish);
  EXPECT_TRUE(r.approached);
  EXPECT_LE(r.max_abs_n, 1e-3) << "max |n| after the approach";
  if (r.start_offset > 1e-3) {
    EXPECT_LE(r.approach_s, 3e-3) << "rejoined at s = " << r.approach_s;
  }
  EXPECT_TRUE(r.passed());
}

std::string label(const ::testing::TestParamInfo<Suite::ParamType>& info) {
  const auto& [file, condition, name] = info.param;
  std::string s = file.substr(0, file.find('.')) + "_" + (condition ? "mismatch" : "nominal") + "_" + name;
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

INSTANTIATE_TEST_SUITE_P(Paths, Suite,
                         ::testing::Combine(::testing::Values("track_pulse_sum.toml", "track_spectral.toml"),
                                            ::testing::Values(0, 1), ::testing::ValuesIn(kCases)),
                         label);

}  // namespace
}  // namespace marangoni::io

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
#include <optional>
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

Scenario load(const std::string& file) {
  Scenario s;
  ScenarioError error;
  EXPECT_TRUE(load_scenario(std::string(MARANGONI_SOURCE_DIR) + "/scenarios/" + file, &s, &error)) << error.what();
  return s;
}

TEST(SuiteBox, ParsesMillimetres) {
  solvers::Box b;
  std::string error;
  ASSERT_TRUE(parse_box_mm("-8,-6,8,6", &b, &error)) << error;
  EXPECT_EQ(b.lower, Vec2(-8e-3, -6e-3));
  EXPECT_EQ(b.upper, Vec2(8e-3, 6e-3));
  ASSERT_TRUE(parse_box_mm(" -8.5, -6 ,8.5,6e0", &b, &error)) << error;
  EXPECT_EQ(b.lower, Vec2(-8.5e-3, -6e-3));
  for (const char* bad : {"", "1,2,3", "1,2,3,4,5", "1,2,3,4,", ",1,2,3,4", "a,b,c,d", "1,2,3,4mm", "nan,0,1,1",
                          "0,0,inf,1", "8,-6,-8,6", "-8,6,8,-6", "0,0,0,1"}) {
    error.clear();
    EXPECT_FALSE(parse_box_mm(bad, &b, &error)) << "'" << bad << "'";
    EXPECT_NE(error.find("box '"), std::string::npos) << error;
  }
}

TEST(SuiteBox, RectangleDomainByDefaultMeshNeedsABox) {
  const Scenario rect = load("track_spectral.toml");
  solvers::Box b;
  std::string error;
  ASSERT_TRUE(suite_box(rect, std::nullopt, &b, &error)) << error;
  EXPECT_EQ(b, rect.domain);

  const Scenario dish = load("dish_suite_mpc.toml");
  ASSERT_EQ(dish.domain_shape, DomainShape::kMesh);
  EXPECT_FALSE(suite_box(dish, std::nullopt, &b, &error));
  EXPECT_NE(error.find("--box"), std::string::npos) << error;
  EXPECT_NE(error.find("whole dish"), std::string::npos) << error;

  solvers::Box given{Vec2(-8e-3, -6e-3), Vec2(8e-3, 6e-3)};
  ASSERT_TRUE(suite_box(dish, given, &b, &error)) << error;
  EXPECT_EQ(b, given);
  // Smaller than the suite is sized for; out of the dish (a corner past the wall).
  error.clear();
  EXPECT_FALSE(suite_box(dish, solvers::Box{Vec2(-4e-3, -3e-3), Vec2(4e-3, 3e-3)}, &b, &error));
  EXPECT_NE(error.find("smaller"), std::string::npos) << error;
  error.clear();
  EXPECT_FALSE(suite_box(dish, solvers::Box{Vec2(25e-3, 25e-3), Vec2(41e-3, 37e-3)}, &b, &error));
  EXPECT_NE(error.find("leaves the domain"), std::string::npos) << error;
}

// In the dish's box every case starts and runs inside the fine part of the
// mesh (meshes/dish_suite.geo: edges <= 0.2 mm over [-11, 11] x [-9, 9] mm),
// at least 3 mm inside its edge when the box is [-8, 8] x [-6, 6] mm.
TEST(SuiteBox, DishSuiteLiesInTheFineMesh) {
  const Scenario dish = load("dish_suite_mpc.toml");
  solvers::Box b;
  std::string error;
  ASSERT_TRUE(suite_box(dish, solvers::Box{Vec2(-8e-3, -6e-3), Vec2(8e-3, 6e-3)}, &b, &error)) << error;
  const solvers::Box fine{Vec2(-8e-3, -6e-3), Vec2(8e-3, 6e-3)};
  const auto suite = mpc::path_suite(b, 1);
  EXPECT_EQ(suite.size(), 24u);
  for (const mpc::PathCase& c : suite) {
    EXPECT_TRUE(fine.contains(c.start)) << c.name;
    for (const Vec2& p : c.waypoints) EXPECT_TRUE(fine.contains(p)) << c.name;
  }
}

TEST(SuiteLabel, NamesTheRealModel) {
  EXPECT_EQ(thermal_model_label(load("track_pulse_sum.toml")), "pulse sum");
  EXPECT_EQ(thermal_model_label(load("track_spectral.toml")), "spectral");
  EXPECT_EQ(thermal_model_label(load("dish_suite_mpc.toml")), "fe (local forecast)");
  EXPECT_EQ(thermal_model_label(load("dish_sec45_cholmod_mpc.toml")), "fe (cholmod forecast)");
  EXPECT_EQ(thermal_model_label(load("dish_sec45_modal_mpc.toml")), "modal");
  EXPECT_EQ(thermal_model_label(load("sec4_5_fe_mpc.toml")), "fe");
}

}  // namespace
}  // namespace marangoni::io

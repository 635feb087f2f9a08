// Tracked-experiment data: the CSV reader's rules (every refusal names file,
// line, column and why), round trips, the archive readers, and the synthetic
// camera checked against numbers computed here: the nominal noise and drop
// rate (statistical bounds stated at each test), frame times k/8 s, a cubic
// that Hermite interpolation reproduces, the plant's own state at the frames,
// GRBL's 0.001 mm quantisation.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "marangoni/io/archive.h"
#include "marangoni/io/estimate.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/synthetic_experiment.h"
#include "marangoni/io/tracked_data.h"
#include "marangoni/mpc/laser_program.h"

namespace mio = marangoni::io;
namespace fs = std::filesystem;
using marangoni::solvers::Vec2;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const std::string kHeader = "t,laser_x,laser_y,laser_on,droplet_x,droplet_y\n";

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("marangoni_tracked_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string write_file(const fs::path& dir, const std::string& name, const std::string& text) {
  const fs::path p = dir / name;
  std::ofstream(p, std::ios::binary) << text;
  return p.string();
}

mio::TrackedData small_data() {
  mio::TrackedData d;
  d.laser_power_in_watts = false;
  for (int k = 0; k < 6; ++k) {
    d.time.push_back(0.125 * k);
    d.laser_position.emplace_back(1e-3 * k / 3.0, -2e-4);
    d.laser_power.push_back(k == 2 ? 0.0 : 1.0);
    d.droplet_position.push_back(k == 3 ? Vec2(kNaN, kNaN) : Vec2(6e-3 + 1e-5 * k / 7.0, 5e-4 - 1e-6 * k));
  }
  return d;
}

TEST(TrackedCsv, WriteThenReadIsTheIdentity) {
  const fs::path dir = scratch("roundtrip");
  const mio::TrackedData d = small_data();
  std::string error;
  const std::string path = (dir / "frames.csv").string();
  ASSERT_TRUE(mio::write_tracked_csv(path, d, &error)) << error;
  mio::TrackedData back;
  mio::CsvError csv;
  ASSERT_TRUE(mio::read_tracked_csv(path, &back, &csv)) << csv.what();
  ASSERT_EQ(back.size(), d.size());
  EXPECT_EQ(back.time, d.time);
  EXPECT_EQ(back.laser_power, d.laser_power);
  EXPECT_EQ(back.dropped_frames(), 1u);
  EXPECT_TRUE(back.dropped(3));
  for (std::size_t i = 0; i < d.size(); ++i) {
    EXPECT_EQ(back.laser_position[i], d.laser_position[i]);  // 17 digits: the same doubles
    if (i != 3) {
      EXPECT_EQ(back.droplet_position[i], d.droplet_position[i]);
    }
  }
  EXPECT_FALSE(back.has_truth());
  EXPECT_FALSE(fs::exists(path + ".partial"));
}

TEST(TrackedCsv, CommentsBlankLinesAndSpacesAreAllowed) {
  const fs::path dir = scratch("comments");
  const std::string path = write_file(dir, "ok.csv",
                                      "# a comment\n\n t , laser_x,laser_y,laser_on,droplet_x,droplet_y\r\n"
                                      "0,0,0,1,1e-3,2e-3\n0.125,0,0,1, , \n# mid\n0.25,0,0,0,1.5e-3,2e-3\n");
  mio::TrackedData d;
  mio::CsvError e;
  ASSERT_TRUE(mio::read_tracked_csv(path, &d, &e)) << e.what();
  ASSERT_EQ(d.size(), 3u);
  EXPECT_EQ(d.time[2], 0.25);
  EXPECT_TRUE(d.dropped(1));
  EXPECT_EQ(d.droplet_position[2], Vec2(1.5e-3, 2e-3));
  EXPECT_EQ(d.laser_power[2], 0.0);
}

// One bad file: the message names the file, the line and (where one is at
// fault) the column, and says why (`reason`, a fragment of the message).
struct BadCase {
  const char* name;
  std::string text;
  int line;
  const char* column;  // "" when the line as a whole is at fault
  const char* reason;
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.name; }

class TrackedCsvRefuses : public ::testing::TestWithParam<BadCase> {};

TEST_P(TrackedCsvRefuses, NamingFileLineColumnAndWhy) {
  const BadCase& c = GetParam();
  const fs::path dir = scratch(c.name);
  const std::string path = write_file(dir, std::string(c.name) + ".csv", c.text);
  mio::TrackedData d;
  mio::CsvError e;
  ASSERT_FALSE(mio::read_tracked_csv(path, &d, &e));
  const std::string what = e.what();
  EXPECT_EQ(e.file, path);
  EXPECT_EQ(e.line, c.line) << what;
  EXPECT_EQ(e.column, c.column) << what;
  EXPECT_NE(what.find(path + ":" + std::to_string(c.line)), std::string::npos) << what;
  if (*c.column) {
    EXPECT_NE(what.find(std::string("column '") + c.column + "'"), std::string::npos) << what;
  }
  EXPECT_NE(what.find(c.reason), std::string::npos) << what;
}

const std::string kRows = "0,0,0,1,1e-3,2e-3\n0.125,0,0,1,1e-3,2e-3\n";

INSTANTIATE_TEST_SUITE_P(
    BadData, TrackedCsvRefuses,
    ::testing::Values(
        BadCase{"decreasing_time", kHeader + kRows + "0.1,0,0,1,1e-3,2e-3\n", 4, "t", "comes before"},
        BadCase{"repeated_time", kHeader + kRows + "0.125,0,0,1,1e-3,2e-3\n", 4, "t", "repeats the time"},
        BadCase{"nan_literal", kHeader + kRows + "0.25,0,0,1,nan,2e-3\n", 4, "droplet_x", "'nan' is not allowed"},
        BadCase{"inf_literal", kHeader + "0,-inf,0,1,1e-3,2e-3\n" + kRows, 2, "laser_x", "'-inf' is not allowed"},
        BadCase{"non_numeric", kHeader + kRows + "0.25,0,abc,1,1e-3,2e-3\n", 4, "laser_y", "'abc' is not a finite number"},
        BadCase{"wrong_header", "t,x,y,power\n" + kRows, 1, "", "the header must be exactly"},
        BadCase{"no_header", "# only a comment\n", 1, "", "has no header"},
        BadCase{"laser_on_half", kHeader + kRows + "0.25,0,0,0.5,1e-3,2e-3\n", 4, "laser_on", "must be 0 (off) or 1 (on)"},
        BadCase{"two_frames", kHeader + kRows, 3, "", "has 2 frames; at least 3"},
        BadCase{"one_droplet_cell_empty", kHeader + kRows + "0.25,0,0,1,,2e-3\n", 4, "droplet_x",
                "a dropped frame leaves both droplet cells empty"},
        BadCase{"other_droplet_cell_empty", kHeader + kRows + "0.25,0,0,1,1e-3,\n", 4, "droplet_y",
                "a dropped frame leaves both"},
        BadCase{"empty_time", kHeader + kRows + ",0,0,1,1e-3,2e-3\n", 4, "t", "is empty"},
        BadCase{"too_few_values", kHeader + kRows + "0.25,0,0,1\n", 4, "", "expected 6 values"},
        BadCase{"long_line", kHeader + kRows + "0.25," + std::string(5000, '1') + ",0,1,1e-3,2e-3\n", 4, "",
                "longer than 4096 characters"},
        BadCase{"nul_byte", kHeader + kRows + std::string("0.25,0,0,1,1e-3,2e-3\0\n", 22), 4, "", "NUL byte"}),
    [](const auto& test) { return std::string(test.param.name); });

TEST(TrackedCsv, RefusesWhatIsNotARegularFile) {
  const fs::path dir = scratch("not_regular");
  mio::TrackedData d;
  mio::CsvError e;
  ASSERT_FALSE(mio::read_tracked_csv(dir.string(), &d, &e));
  EXPECT_EQ(e.file, dir.string());
  EXPECT_NE(e.what().find("is a directory"), std::string::npos) << e.what();
  ASSERT_FALSE(mio::read_tracked_csv("/dev/zero", &d, &e));
  EXPECT_NE(e.what().find("/dev/zero: the CSV file is a device"), std::string::npos) << e.what();
  ASSERT_FALSE(mio::read_tracked_csv((dir / "missing.csv").string(), &d, &e));
  EXPECT_NE(e.what().find("cannot open"), std::string::npos) << e.what();
}

// ---- Archives ---------------------------------------------------------------

mio::Archive simulation_archive(std::size_t n) {
  mio::Archive a;
  a.provenance.scenario_text = "[meta]\nname = \"x\"\n";
  auto& s = a.series;
  for (std::size_t i = 0; i < n; ++i) {
    marangoni::solvers::PlantState p;
    p.time = 0.01 * double(i);
    p.gantry.position = {1e-3 * double(i), 0.0};
    p.laser_power = 0.42;
    p.droplet.position = {5e-3 + 1e-5 * double(i), 1e-3};
    p.droplet.velocity = {1e-3, 0.0};
    p.gradient = {-3.0, double(i)};
    s.append(p);
  }
  return a;
}

TEST(TrackedArchive, ReadsASimulationWithItsTruth) {
  const fs::path dir = scratch("sim");
  const std::string path = (dir / "sim.h5").string();
  std::string error;
  ASSERT_TRUE(mio::write_archive(path, simulation_archive(5), &error)) << error;
  mio::TrackedData d;
  ASSERT_TRUE(mio::read_tracked(path, &d, &error)) << error;
  EXPECT_EQ(d.source, mio::TrackedSource::kSimulation);
  ASSERT_EQ(d.size(), 5u);
  EXPECT_EQ(d.time[3], 0.03);
  EXPECT_EQ(d.true_gradient[4], Vec2(-3.0, 4.0));
  EXPECT_EQ(d.true_velocity[2], Vec2(1e-3, 0.0));
  EXPECT_EQ(d.laser_position[2], Vec2(2e-3, 0.0));
  EXPECT_EQ(d.laser_power[1], 0.42);
  EXPECT_EQ(d.scenario_text, "[meta]\nname = \"x\"\n");
}

TEST(TrackedArchive, RefusesBadSimulationsNamingFileAndDataset) {
  const fs::path dir = scratch("badsim");
  struct Case {
    const char* name;
    void (*spoil)(mio::Archive*);
    const char* message;
  };
  const Case cases[] = {
      {"nan", [](mio::Archive* a) { a->series.droplet_position[3] = kNaN; },
       "/timeseries/droplet_position holds NaN"},
      {"decreasing", [](mio::Archive* a) { a->series.time[3] = 0.0; }, "/timeseries/t does not strictly increase at row 4"},
      {"two_rows", [](mio::Archive* a) { *a = simulation_archive(2); }, "/timeseries/t has 2 rows"},
  };
  for (const Case& c : cases) {
    mio::Archive a = simulation_archive(5);
    c.spoil(&a);
    const std::string path = (dir / (std::string(c.name) + ".h5")).string();
    std::string error;
    ASSERT_TRUE(mio::write_archive(path, a, &error)) << error;
    mio::TrackedData d;
    ASSERT_FALSE(mio::read_tracked(path, &d, &error)) << c.name;
    EXPECT_NE(error.find(path + ": "), std::string::npos) << error;
    EXPECT_NE(error.find(c.message), std::string::npos) << error;
  }
  std::string error;
  mio::TrackedData d;
  const std::string junk = write_file(dir, "junk.h5", "not hdf5");
  ASSERT_FALSE(mio::read_tracked(junk, &d, &error));
  EXPECT_NE(error.find(junk), std::string::npos) << error;
}

TEST(TrackedArchive, ReadsAGantryRunsCameraAndRefusesAMissingDataset) {
  const fs::path dir = scratch("gantry");
  mio::Archive a = simulation_archive(10);
  a.datasets["hw/camera/t"] = {{3}, {0.0, 0.045, 0.09}, "s"};
  a.datasets["hw/camera/droplet"] = {{3, 2}, {1e-3, 2e-3, 1.1e-3, 2e-3, 1.2e-3, 2.1e-3}, "m"};
  const std::string path = (dir / "run.h5").string();
  std::string error;
  ASSERT_TRUE(mio::write_archive(path, a, &error)) << error;
  mio::TrackedData d;
  ASSERT_TRUE(mio::read_tracked(path, &d, &error)) << error;
  EXPECT_EQ(d.source, mio::TrackedSource::kGantry);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_FALSE(d.has_truth());
  EXPECT_EQ(d.droplet_position[2], Vec2(1.2e-3, 2.1e-3));
  // The laser at 0.045 s, halfway between the records at 0.04 and 0.05 s: 4.5 mm.
  EXPECT_NEAR(d.laser_position[1].x(), 4.5e-3, 1e-15);

  // Lengths that disagree (write_archive keeps /timeseries consistent; the
  // camera's datasets are free-form).
  a.datasets["hw/camera/t"] = {{4}, {0.0, 0.045, 0.09, 0.1}, "s"};
  const std::string mismatch = (dir / "mismatch.h5").string();
  ASSERT_TRUE(mio::write_archive(mismatch, a, &error)) << error;
  ASSERT_FALSE(mio::read_tracked(mismatch, &d, &error));
  EXPECT_NE(error.find(mismatch + ": /hw/camera/droplet has 3 rows; /hw/camera/t has 4"), std::string::npos) << error;

  a.datasets.erase("hw/camera/droplet");
  const std::string bad = (dir / "bad.h5").string();
  ASSERT_TRUE(mio::write_archive(bad, a, &error)) << error;
  ASSERT_FALSE(mio::read_tracked(bad, &d, &error));
  EXPECT_NE(error.find(bad + ": /hw/camera/droplet is missing"), std::string::npos) << error;
}

// ---- The synthetic camera ----------------------------------------------------

// A dense record of x(t) = (a t^3 + c, b t), v = x', records every 10 ms.
mio::TrackedData cubic_record(double duration) {
  mio::TrackedData d;
  d.source = mio::TrackedSource::kSimulation;
  const double a = 1e-4, b = 2e-3, c = 1e-3;
  for (long i = 0; 0.01 * double(i) <= duration + 1e-12; ++i) {
    const double t = 0.01 * double(i);
    d.time.push_back(t);
    d.laser_position.emplace_back(t, 0.0);
    d.laser_power.push_back(0.42);
    d.droplet_position.emplace_back(a * t * t * t + c, b * t);
    d.true_position.push_back(d.droplet_position.back());
    d.true_velocity.emplace_back(3 * a * t * t, b);
    d.true_gradient.emplace_back(t, -t);
  }
  return d;
}

TEST(SyntheticCamera, FramesAtKOverEightWithTheCubicReproduced) {
  mio::TrackedData frames;
  mio::CameraOptions o;
  o.position_noise = 0.0;
  std::string error;
  ASSERT_TRUE(mio::sample_camera(cubic_record(3.0), o, &frames, &error)) << error;
  ASSERT_EQ(frames.size(), 25u);  // 0, 1/8, ..., 24/8 = 3 s
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const double t = double(k) * 0.125;
    EXPECT_EQ(frames.time[k], t);
    // Cubic Hermite is exact for a cubic (to rounding).
    EXPECT_NEAR(frames.true_position[k].x(), 1e-4 * t * t * t + 1e-3, 1e-17);
    EXPECT_NEAR(frames.true_position[k].y(), 2e-3 * t, 1e-17);
    EXPECT_NEAR(frames.true_gradient[k].x(), t, 1e-14);
    EXPECT_NEAR(frames.laser_position[k].x(), t, 1e-14);
    EXPECT_EQ(frames.droplet_position[k], frames.true_position[k]);
  }
}

TEST(SyntheticCamera, NoiseAndDropRateMatchTheirNominalValues) {
  // 2000 s at 8 fps: N = 16001 frames. Bounds of 5 standard errors (a false
  // alarm about once in 1.7 million runs; the seed is fixed anyway):
  //  drop rate p = 0.1: SE = sqrt(p (1 - p) / N) = 2.4e-3, bound 0.012;
  //  sigma^ from ~28800 samples: SE = sigma / sqrt(2 n) = 0.42 %, bound 2.1 %;
  //  mean: SE = sigma / sqrt(n) = 1.1e-3 mm, bound 5.5e-3 mm;
  //  fraction within one sigma 0.6827: SE = sqrt(0.68 0.32 / n) = 2.7e-3, bound 0.014.
  mio::TrackedData dense = cubic_record(2000.0);
  mio::CameraOptions o;
  o.drop_probability = 0.1;
  o.seed = 42;
  const double sigma = 90e-3 / 480.0;
  EXPECT_EQ(o.position_noise, sigma);
  mio::TrackedData frames;
  std::string error;
  ASSERT_TRUE(mio::sample_camera(dense, o, &frames, &error)) << error;
  ASSERT_EQ(frames.size(), 16001u);
  const double n_frames = double(frames.size());
  EXPECT_NEAR(double(frames.dropped_frames()) / n_frames, 0.1, 0.012);
  double sum = 0.0, sum2 = 0.0, within = 0.0, n = 0.0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    if (frames.dropped(k)) continue;
    const Vec2 e = frames.droplet_position[k] - frames.true_position[k];
    for (double x : {e.x(), e.y()}) {
      sum += x, sum2 += x * x, n += 1.0;
      within += std::abs(x) <= sigma ? 1.0 : 0.0;
    }
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 5.5e-6);
  EXPECT_NEAR(sd / sigma, 1.0, 0.021);
  EXPECT_NEAR(within / n, 0.682689492, 0.014);

  // The noise of a frame does not depend on the drop probability.
  mio::TrackedData no_drops;
  o.drop_probability = 0.0;
  ASSERT_TRUE(mio::sample_camera(dense, o, &no_drops, &error)) << error;
  for (std::size_t k = 0; k < 100; ++k)
    if (!frames.dropped(k)) {
      EXPECT_EQ(frames.droplet_position[k], no_drops.droplet_position[k]);
    }
}

TEST(SyntheticCamera, RefusesBadOptions) {
  mio::TrackedData frames;
  std::string error;
  mio::CameraOptions o;
  o.frame_rate = 0.0;
  EXPECT_FALSE(mio::sample_camera(cubic_record(1.0), o, &frames, &error));
  o = {};
  o.drop_probability = 1.0;
  EXPECT_FALSE(mio::sample_camera(cubic_record(1.0), o, &frames, &error));
  o = {};
  EXPECT_FALSE(mio::sample_camera(cubic_record(0.2), o, &frames, &error));  // 2 frames
  EXPECT_NE(error.find("2 frames"), std::string::npos) << error;
}

TEST(SyntheticExperiment, StepDividesTheFramePeriod) {
  EXPECT_DOUBLE_EQ(mio::synthetic_step(0.01, 8.0), 0.125 / 13.0);
  EXPECT_DOUBLE_EQ(mio::synthetic_step(0.005, 8.0), 0.005);
  EXPECT_DOUBLE_EQ(mio::synthetic_step(0.0125, 8.0), 0.0125);
}

// The truth at the frames is the plant's state there: a plant stepped here,
// as `simulate` steps it, at the synthetic step (13 steps per frame).
TEST(SyntheticExperiment, TruthIsThePlantsStateAtTheFrames) {
  mio::Scenario s;
  mio::ScenarioError se;
  ASSERT_TRUE(mio::load_scenario(MARANGONI_SOURCE_DIR "/scenarios/exp1_tracked.toml", &s, &se)) << se.what();
  mio::SyntheticOptions o;
  o.duration = 2.0;
  o.camera.seed = 7;
  mio::TrackedData frames;
  std::string error;
  ASSERT_TRUE(mio::synthesize_experiment(s, o, &frames, &error)) << error;
  ASSERT_EQ(frames.size(), 17u);

  mio::Scenario here = s;
  here.step = 0.125 / 13.0;
  marangoni::solvers::Plant plant = mio::make_plant(here);
  auto program = mio::make_program(here);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    EXPECT_EQ(frames.time[k], 0.125 * double(k));
    EXPECT_NEAR(plant.state().time, 0.125 * double(k), 1e-12);
    EXPECT_EQ(frames.true_position[k], plant.state().droplet.position) << k;
    EXPECT_EQ(frames.true_velocity[k], plant.state().droplet.velocity) << k;
    EXPECT_EQ(frames.true_gradient[k], plant.state().gradient) << k;
    EXPECT_EQ(frames.laser_position[k], plant.state().gantry.position) << k;
    EXPECT_LE((frames.droplet_position[k] - frames.true_position[k]).norm(), 6.0 * 90e-3 / 480.0);
    for (int j = 0; j < 13 && k + 1 < frames.size(); ++j)
      plant.step(program->command(plant.next_time(), plant.state()));
  }
  EXPECT_NE(frames.true_gradient.back(), Vec2::Zero());
}

TEST(SyntheticGantry, ReportsAreTheTruthQuantisedToAMicrometre) {
  mio::Scenario s;
  mio::ScenarioError se;
  ASSERT_TRUE(mio::load_scenario(MARANGONI_SOURCE_DIR "/scenarios/tab4_1_gantry_corner.toml", &s, &se)) << se.what();
  mio::GantryReportOptions o;
  o.report_every = 5;
  o.duration = 1.0;
  mio::GantryExperiment g;
  std::string error;
  ASSERT_TRUE(mio::synthesize_gantry(s, o, &g, &error)) << error;
  ASSERT_EQ(g.time.size(), 101u);  // t = 0 and 100 steps
  ASSERT_EQ(g.report_time.size(), 21u);
  EXPECT_EQ(g.parameters.mass, 1.0);
  bool moved = false;
  for (std::size_t r = 0; r < g.report_time.size(); ++r) {
    const std::size_t k = g.report_step[r];
    EXPECT_EQ(k, 5 * r);
    EXPECT_EQ(g.report_time[r], g.time[k]);
    for (int a = 0; a < 2; ++a) {
      const double um = g.report_position[r][a] * 1e6;
      EXPECT_NEAR(um, std::round(um), 1e-6);  // a whole number of micrometres
      EXPECT_LE(std::abs(g.report_position[r][a] - g.position[k][a]), 0.5e-6 + 1e-12);
    }
    moved = moved || g.current[k].norm() > 0.0;
  }
  EXPECT_TRUE(moved);
  EXPECT_EQ(g.position[0], Vec2(1e-3, 2e-3));  // [gantry] position
  mio::Scenario no_gantry;
  ASSERT_TRUE(mio::load_scenario(MARANGONI_SOURCE_DIR "/scenarios/exp3_fixed_spot.toml", &no_gantry, &se));
  EXPECT_FALSE(mio::synthesize_gantry(no_gantry, o, &g, &error));
  EXPECT_NE(error.find("no gantry dynamics"), std::string::npos) << error;
}

// ---- The estimate run (io/estimate.h) ---------------------------------------

// Divided differences are exact for a quadratic: x = v0 t + a t^2 / 2 on
// uneven frames, linear drag, so g_k = (m a + c (v0 + a t_k)) / b exactly.
TEST(DoubleDifferencedGradient, IsExactForAQuadraticPath) {
  marangoni::solvers::DropletParameters p;
  p.drag_law = marangoni::solvers::DragLaw::kLinear;
  p.drag = 2.187e-5;
  const Vec2 v0(1e-3, -2e-4), a(3e-4, 1e-4);
  mio::TrackedData d;
  const double times[] = {0.0, 0.125, 0.3, 0.375, 0.5, 0.7};
  for (double t : times) {
    d.time.push_back(t);
    d.laser_position.emplace_back(0.0, 0.0);
    d.laser_power.push_back(1.0);
    d.droplet_position.push_back(v0 * t + 0.5 * a * t * t);
  }
  d.droplet_position[4] = Vec2(kNaN, kNaN);  // frames 3, 4 and 5 lack a neighbour
  const std::vector<Vec2> g = mio::double_differenced_gradient(d, p);
  ASSERT_EQ(g.size(), 6u);
  for (std::size_t k : {0u, 3u, 4u, 5u}) EXPECT_TRUE(std::isnan(g[k].x())) << k;
  for (std::size_t k : {1u, 2u}) {
    const Vec2 want = (p.mass * a + p.drag * (v0 + a * d.time[k])) / p.thermal_gain;
    EXPECT_NEAR(g[k].x(), want.x(), 1e-9 * want.norm()) << k;
    EXPECT_NEAR(g[k].y(), want.y(), 1e-9 * want.norm()) << k;
  }
}

TEST(RunEstimate, RefusesARankDeficientSetupAndADualWithoutScenario) {
  mio::TrackedData d = small_data();
  mio::EstimateOptions o;
  o.filter.input_model = marangoni::estimation::InputModel::kFree;
  o.filter.discretisation = marangoni::estimation::DropletDiscretisation::kExplicitEuler;
  mio::Archive a;
  std::string report, error;
  EXPECT_EQ(mio::run_estimate(d, nullptr, o, &a, &report, &error), mio::EstimateOutcome::kBadInput);
  EXPECT_TRUE(a.datasets.empty());
  o = {};
  o.estimator = mio::EstimatorKind::kDropletDual;
  EXPECT_EQ(mio::run_estimate(d, nullptr, o, &a, &report, &error), mio::EstimateOutcome::kBadInput);
  EXPECT_NE(error.find("needs a scenario"), std::string::npos) << error;
}

}  // namespace

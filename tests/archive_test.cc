// HDF5 archives: round trip, atomic replacement under SIGKILL, and the end
// to end run of `marangoni simulate` on a preset.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "marangoni/io/archive.h"
#include "marangoni/io/scenario.h"
#include "test_util.h"

namespace mio = marangoni::io;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("marangoni_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Archive, WriteThenReadIsTheIdentity) {
  const fs::path dir = scratch("roundtrip");
  mio::Archive a;
  a.provenance = mio::current_provenance("x.toml", "[liquid]\ndensity = 997.0\n# \"quoted\"", "marangoni simulate x.toml");
  std::mt19937_64 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; k < 57; ++k) {
    marangoni::solvers::PlantState s;
    s.time = 0.01 * k;
    s.gantry.position = {n(rng), n(rng)};
    s.gantry.velocity = {n(rng), n(rng)};
    s.gantry.current = {n(rng), n(rng)};
    s.laser_target = {n(rng), n(rng)};
    s.laser_power = std::abs(n(rng));
    s.droplet.position = {n(rng), n(rng)};
    s.droplet.velocity = {n(rng), n(rng)};
    s.temperature = n(rng);
    s.gradient = {n(rng), n(rng)};
    a.series.append(s);
  }
  a.snapshots.x = {0.0, 1.0, 2.0};
  a.snapshots.y = {0.0, 0.5};
  a.snapshots.time = {0.1, 0.2};
  for (int i = 0; i < 12; ++i) a.snapshots.temperature.push_back(n(rng));
  a.summary = {{"steps", 56.0}, {"final_time", 0.56}};
  a.datasets["hw/log/t"] = {{3}, {0.0, 0.5, 1.25}, "s"};
  // Text rows of any length, an empty one and UTF-8 among them.
  a.texts["hw/log/text"] = {"$J=G90 G21 X1.000 Y2.000 F600", "", "<Idle|MPos:0.000,0.000,0.000|FS:0,0> \u00b5m"};
  a.texts["hw/faults/what"] = {};
  std::string error;
  ASSERT_TRUE(mio::write_archive((dir / "a.h5").string(), a, &error)) << error;
  mio::Archive b;
  ASSERT_TRUE(mio::read_archive((dir / "a.h5").string(), &b, &error)) << error;
  EXPECT_TRUE(a == b);
  EXPECT_FALSE(a.provenance.git_commit.empty());
  EXPECT_EQ(b.provenance.scenario_text, a.provenance.scenario_text);
  // Nothing else is left beside the archive.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
  // A file that is not an archive is refused with its name.
  std::ofstream(dir / "junk.h5") << "not hdf5";
  EXPECT_FALSE(mio::read_archive((dir / "junk.h5").string(), &b, &error));
  EXPECT_NE(error.find("junk.h5"), std::string::npos);
  fs::remove_all(dir);
}

// A run killed with SIGKILL at any moment leaves the previous complete
// archive untouched (or, if it finished first, a new complete one).
TEST(Archive, SigkillMidRunLeavesThePreviousCompleteArchive) {
  const fs::path dir = scratch("sigkill");
  const std::string scenario = std::string(MARANGONI_SOURCE_DIR) + "/scenarios/exp3_classical.toml";
  const fs::path out = dir / "run.h5";
  auto run = [&](double kill_after_s) {
    const pid_t pid = fork();
    if (pid == 0) {
      const int null = ::open("/dev/null", O_WRONLY);
      dup2(null, 1);
      dup2(null, 2);
      execl(MARANGONI_BINARY, MARANGONI_BINARY, "simulate", scenario.c_str(), "-o", out.c_str(),
            "--no-progress", static_cast<char*>(nullptr));
      _exit(127);
    }
    if (kill_after_s >= 0) {
      std::this_thread::sleep_for(std::chrono::duration<double>(kill_after_s));
      kill(pid, SIGKILL);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    return status;
  };
  // The first kill comes before anything could be written: no file at all.
  run(0.05);
  EXPECT_FALSE(fs::exists(out));
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(WEXITSTATUS(run(-1)), 0);
  const double full = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string previous = slurp(out);
  std::string error;
  mio::Archive a;
  ASSERT_TRUE(mio::read_archive(out.string(), &a, &error)) << error;
  int killed = 0, kept_previous = 0;
  for (int trial = 0; trial < 8; ++trial) {
    const int status = run(full * (0.2 + 0.11 * trial));  // up to 97% of a run, the write included
    const bool same = slurp(out) == previous;
    ASSERT_TRUE(mio::read_archive(out.string(), &a, &error)) << error;
    if (WIFSIGNALED(status)) {
      ++killed;
      // Killed before the rename: the previous archive, byte for byte; killed
      // after it (while printing the summary): the new one, complete.
      if (same) ++kept_previous;
      else EXPECT_EQ(a.series.size(), std::size_t(6001)) << "trial " << trial;
    }
  }
  EXPECT_GE(kept_previous, 3);
  EXPECT_GE(killed, 4);
  fs::remove_all(dir);
}

TEST(EndToEnd, SimulatePresetAndCheckTheArchive) {
  const fs::path dir = scratch("e2e");
  const std::string scenario = std::string(MARANGONI_SOURCE_DIR) + "/scenarios/exp3_classical.toml";
  const auto r = marangoni::testing::run_command(std::string(MARANGONI_BINARY) + " simulate " + scenario +
                                                 " -o " + (dir / "exp3.h5").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("droplet"), std::string::npos);
  EXPECT_NE(r.output.find("wall time"), std::string::npos);

  mio::Scenario s;
  mio::ScenarioError se;
  ASSERT_TRUE(mio::load_scenario(scenario, &s, &se));
  mio::Archive a;
  std::string error;
  ASSERT_TRUE(mio::read_archive((dir / "exp3.h5").string(), &a, &error)) << error;
  const std::size_t n = std::size_t(std::lround(s.duration / s.step)) + 1;
  ASSERT_EQ(a.series.size(), n);
  EXPECT_EQ(a.series.droplet_position.size(), 2 * n);
  EXPECT_NEAR(a.series.time.back(), s.duration, 1e-9);
  EXPECT_EQ(a.provenance.scenario_text, slurp(scenario));
  EXPECT_NE(a.provenance.command_line.find("simulate"), std::string::npos);
  EXPECT_EQ(a.snapshots.time.size(), 7u);  // every 10 s over 60 s
  EXPECT_EQ(a.snapshots.temperature.size(), 7u * s.snapshot_nx * s.snapshot_ny);
  // Physically sensible: b_D < 0 pushes the droplet away from the fixed spot,
  // the temperature rise is never negative and the laser stays put.
  double previous = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double d = std::hypot(a.series.droplet_position[2 * k] - a.series.laser_position[2 * k],
                                a.series.droplet_position[2 * k + 1] - a.series.laser_position[2 * k + 1]);
    EXPECT_GE(d, previous - 1e-12);
    previous = d;
    EXPECT_GE(a.series.temperature[k], 0.0);
  }
  EXPECT_GT(previous, 2 * 3e-3);
  // The summary is the series' last row.
  EXPECT_DOUBLE_EQ(a.summary.at("final_droplet_y"), a.series.droplet_position[2 * n - 1]);
  EXPECT_DOUBLE_EQ(a.summary.at("final_time"), a.series.time.back());
  fs::remove_all(dir);
}

}  // namespace

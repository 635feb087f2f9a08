// Hostile input (issue 11): limits before the parser, ranges on derived
// quantities, the resource estimate, non-regular inputs and outputs, exact
// step times and the non-finite guard. Each expectation is a number or a rule
// computed here, not by the code under test.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "marangoni/io/archive.h"
#include "marangoni/io/csv.h"
#include "marangoni/io/resources.h"
#include "marangoni/io/scenario.h"
#include "marangoni/mpc/laser_program.h"
#include "marangoni/mpc/simulation.h"
#include "marangoni/solvers/fe_mesh.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "test_util.h"

namespace mio = marangoni::io;
namespace fs = std::filesystem;
using marangoni::solvers::Vec2;

namespace {

const std::string kScenarios = std::string(MARANGONI_SOURCE_DIR) + "/scenarios";

const char* kBase = marangoni::testing::kFixedSpotScenario;

std::string edit(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return at == std::string::npos ? s : s.replace(at, from.size(), to);
}
std::string edit(const std::string& from, const std::string& to) { return edit(kBase, from, to); }

mio::ScenarioError reject(const std::string& text) {
  mio::Scenario s;
  mio::ScenarioError e;
  EXPECT_FALSE(mio::parse_scenario(text, "bad.toml", &s, &e)) << text.substr(0, 200);
  return e;
}

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("marangoni_hard_" + std::to_string(getpid()) + "_" +
                                        std::to_string(counter()++));
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  static int& counter() {
    static int n = 0;
    return n;
  }
};

// --- Before toml++: nesting that would overflow its recursion ---------------

TEST(Hardening, DeepTableHeaderIsRefusedBeforeParsing) {
  std::string header = "[a";
  for (int i = 0; i < 35000; ++i) header += ".a";
  const auto e = reject(std::string(kBase) + header + "]\n");
  EXPECT_NE(e.message.find("dotted parts"), std::string::npos) << e.what();
  EXPECT_EQ(e.line, 29);  // the header's line: kBase has 28
}

TEST(Hardening, DottedKeyOfFiftyThousandPartsIsRefused) {
  std::string key = "x";
  for (int i = 0; i < 50000; ++i) key += ".x";
  const auto e = reject(std::string(kBase) + key + " = 1\n");
  EXPECT_NE(e.message.find("dotted parts"), std::string::npos) << e.what();
}

TEST(Hardening, NestedArraysAndInlineTablesAreRefused) {
  const auto arrays = reject(std::string(kBase) + "z = " + std::string(30000, '[') + std::string(30000, ']') + "\n");
  EXPECT_NE(arrays.message.find("nest more than"), std::string::npos) << arrays.what();
  std::string tables = "z = ";
  for (int i = 0; i < 30000; ++i) tables += "{a = ";
  const auto inline_tables = reject(std::string(kBase) + tables + "1" + std::string(30000, '}') + "\n");
  EXPECT_NE(inline_tables.message.find("nest more than"), std::string::npos) << inline_tables.what();
}

TEST(Hardening, DotsInsideStringsValuesAndCommentsAreNotKeyParts) {
  // 40 dots in a string, a comment and float values: all legal.
  const std::string text = edit("[program]", "[meta]\nname = \"" + std::string(40, '.') +
                                                 "\" # " + std::string(40, '.') + "\n\n[program]") +
                           "";
  mio::Scenario s;
  mio::ScenarioError e;
  EXPECT_TRUE(mio::parse_scenario(text, "ok.toml", &s, &e)) << e.what();
}

TEST(Hardening, OversizedScenarioFileIsRefused) {
  const auto e = reject(std::string(kBase) + "#" + std::string(5u << 20, 'x') + "\n");
  EXPECT_NE(e.message.find("at most"), std::string::npos) << e.what();
}

// --- Ranges of keys and of derived quantities -------------------------------

struct RangeCase {
  const char* from;
  const char* to;
  const char* key;
};

TEST(Hardening, HugeAndTinyValuesAreRefusedNamingTheKey) {
  const RangeCase cases[] = {
      {"absorption = 70.7", "absorption = 1e308", "liquid.absorption"},
      {"thermal_gain = -7.5e-8", "thermal_gain = 1e308", "droplet.thermal_gain"},
      {"position = [0.0, 3e-3]", "position = [0.0, 3e-3]\nvelocity = [1e308, 0.0]", "droplet.velocity"},
      {"mass = 1.66e-5", "mass = 1e-308", "droplet.mass"},
      {"drag = 1.27e-5", "drag = 1e308", "droplet.drag"},
      {"density = 997.0", "density = 5e-324", "liquid.density"},
      {"radius = 1.0e-3", "radius = 1e-300", "laser.radius"},
      {"x = [-0.01, 0.01]", "x = [-1e300, 1e300]", "domain.x"},
      {"duration = 1.0", "duration = 1e308", "time.duration"},
      {"step = 0.01", "step = 1e-308", "time.step"},
      {"[program]", "[gantry]\ndynamics = true\nmass = 1e308\nfriction = 1.0\ngain = 1.0\nmax_current = 1.0\nmax_speed = 0.1\n\n[program]", "gantry.mass"},
      {"[program]", "[gantry]\ndynamics = true\nmass = 1.0\nfriction = 1.0\ngain = 1e-308\nmax_current = 1.0\nmax_speed = 0.1\n\n[program]", "gantry.gain"},
  };
  for (const auto& c : cases) {
    const auto e = reject(edit(c.from, c.to));
    EXPECT_EQ(e.key, c.key) << e.what();
    EXPECT_GT(e.line, 0) << e.what();
  }
}

TEST(Hardening, StepCountAboveTheLimitNamesTimeStep) {
  // 2 s / 1e-9 s = 2e9 steps > 1e9.
  const auto e = reject(edit(edit("duration = 1.0", "duration = 2.0"), "step = 0.01", "step = 1e-9"));
  EXPECT_EQ(e.key, "time.step");
  EXPECT_NE(e.message.find("2e+09 steps"), std::string::npos) << e.what();
}

TEST(Hardening, FeElementSizeThatWouldOverflowTheCountIsRefused) {
  marangoni::solvers::RectMesh mesh;
  std::string error;
  const marangoni::solvers::Box box{{0.0, 0.0}, {0.05, 0.02}};
  EXPECT_FALSE(marangoni::solvers::RectMesh::Create(box, 1e-21, &mesh, &error));
  EXPECT_NE(error.find("per axis"), std::string::npos) << error;
  const marangoni::solvers::Box huge{{-1e300, -1e300}, {1e300, 1e300}};
  EXPECT_FALSE(marangoni::solvers::RectMesh::Create(huge, 1e-3, &mesh, &error));
  // A sane mesh is unaffected: 0.05 / 1e-3 = 50 and 0.02 / 1e-3 = 20 elements.
  ASSERT_TRUE(marangoni::solvers::RectMesh::Create(box, 1e-3, &mesh, &error)) << error;
  EXPECT_EQ(mesh.nx(), 50u);
  EXPECT_EQ(mesh.ny(), 20u);
}

TEST(Hardening, ARepeatedPointOrAReversalIsBlamedOnThePoints) {
  const std::string mpc = "[path]\npoints = POINTS\nfillet_radius = 1e-3\n\n[mpc]\nhorizon = 1.0\nstep = 0.03\n";
  auto with = [&](const std::string& points) {
    return edit("[program]\ntype = \"fixed\"\nposition = [0.0, 0.0]\n", edit(mpc, "POINTS", points));
  };
  const auto same = reject(with("[[-5e-3, 0.0], [0.0, 0.0], [0.0, 0.0], [5e-3, 0.0]]"));
  EXPECT_EQ(same.key, "path.points");
  EXPECT_NE(same.message.find("points 2 and 3 are the same"), std::string::npos) << same.what();
  const auto back = reject(with("[[-5e-3, 0.0], [5e-3, 0.0], [0.0, 0.0]]"));
  EXPECT_EQ(back.key, "path.points");
  EXPECT_NE(back.message.find("turns back on itself"), std::string::npos) << back.what();
}

TEST(Hardening, DeletedDomainXIsReportedAsMissingNotAsATypoOfY) {
  const auto e = reject(edit("x = [-0.01, 0.01]\n", ""));
  EXPECT_EQ(e.key, "domain.x") << e.what();
  EXPECT_NE(e.message.find("required key is missing"), std::string::npos) << e.what();
  // A real typo still gets the hint.
  const auto typo = reject(edit("density = 997.0", "densty = 997.0"));
  EXPECT_NE(typo.message.find("did you mean 'density'"), std::string::npos) << typo.what();
}

TEST(Hardening, SnapshotsMoreOftenThanStepsAreRefused) {
  const auto e = reject(std::string(kBase) + "\n[output]\nsnapshot_interval = 1e-9\n");
  EXPECT_EQ(e.key, "output.snapshot_interval") << e.what();
}

// --- The resource estimate --------------------------------------------------

mio::Scenario load(const std::string& text) {
  mio::Scenario s;
  mio::ScenarioError e;
  EXPECT_TRUE(mio::parse_scenario(text, "ok.toml", &s, &e)) << e.what();
  return s;
}

TEST(Hardening, EstimateCountsTheTab45MeshAndTheSteps) {
  mio::Scenario s;
  mio::ScenarioError e;
  ASSERT_TRUE(mio::load_scenario(kScenarios + "/sec4_5_spectral_mpc.toml", &s, &e)) << e.what();
  const mio::ResourceEstimate r = mio::estimate_resources(s);
  // 16 mm / 0.3 mm -> 53 elements, 12 / 0.3 = 40: (53 - 1) x (40 - 1) free nodes.
  EXPECT_EQ(r.unknowns, 52.0 * 39.0);
  EXPECT_NEAR(r.steps, 6.0 / 0.01, 1e-9);
  EXPECT_NEAR(r.mpc_solves, 6.0 / 0.03, 1e-9);
  EXPECT_NEAR(r.snapshots, std::floor(6.0 / 2.0) + 2, 0.0);
  // Every shipped scenario passes the default limits.
  for (const auto& f : fs::directory_iterator(kScenarios)) {
    if (f.path().extension() != ".toml") continue;
    mio::Scenario p;
    ASSERT_TRUE(mio::load_scenario(f.path().string(), &p, &e)) << e.what();
    EXPECT_TRUE(mio::check_resources(p, f.path().string(), {8e9, 3600.0}, nullptr, &e)) << e.what();
  }
}

TEST(Hardening, AbsurdSizesAreRefusedByTheEstimateNamingTheKey) {
  const mio::ResourceLimits limits{8e9, 3600.0};
  mio::ScenarioError e;
  // Spectral at 2 um on 50 x 20 mm: 25000 x 10000 elements, 2.5e8 unknowns.
  const auto spectral = load(edit(edit("x = [-0.01, 0.01]\ny = [-0.01, 0.01]", "x = [0.0, 0.05]\ny = [0.0, 0.02]"),
                                  "[program]\ntype = \"fixed\"\nposition = [0.0, 0.0]",
                                  "[thermal]\nmodel = \"spectral\"\nelement_size = 2e-6\n\n[program]\ntype = \"fixed\"\nposition = [0.01, 0.01]"));
  EXPECT_NEAR(mio::estimate_resources(spectral).unknowns, 24999.0 * 9999.0, 1.0);
  EXPECT_FALSE(mio::check_resources(spectral, "s.toml", limits, nullptr, &e));
  EXPECT_EQ(e.key, "thermal.element_size") << e.what();
  // FE at 1e-7 m on 20 x 20 mm: 4e10 unknowns.
  const auto fe = load(edit("[program]", "[thermal]\nmodel = \"fe\"\nelement_size = 1e-7\n\n[program]"));
  EXPECT_FALSE(mio::check_resources(fe, "s.toml", limits, nullptr, &e));
  EXPECT_EQ(e.key, "thermal.element_size") << e.what();
  // 2000 x 2000 snapshots every step for 1 s: 102 x 4e6 x 8 bytes = 3.3 GB.
  const auto snaps = load(std::string(kBase) + "\n[output]\nsnapshot_interval = 0.01\nsnapshot_grid = [2000, 2000]\n");
  EXPECT_FALSE(mio::check_resources(snaps, "s.toml", {1e9, 3600.0}, nullptr, &e));
  EXPECT_EQ(e.key, "output.snapshot_grid") << e.what();
  // 1e7 exact pulse-sum steps: ~1e14 pulse-term evaluations, days.
  const auto long_run = load(edit("duration = 1.0", "duration = 1e5"));
  EXPECT_FALSE(mio::check_resources(long_run, "s.toml", limits, nullptr, &e));
  EXPECT_EQ(e.key, "time.step") << e.what();
  EXPECT_NE(e.message.find("--force"), std::string::npos) << e.what();
}

// --- Inputs that are not regular files ---------------------------------------

TEST(Hardening, CsvReaderRefusesDevicesFifosDirectoriesLongLinesAndNul) {
  TempDir dir;
  std::vector<std::vector<double>> rows;
  mio::CsvError e;
  EXPECT_FALSE(mio::read_numeric_csv("/dev/zero", {"x", "y"}, {"m", "m"}, &rows, &e));
  EXPECT_NE(e.message.find("device"), std::string::npos) << e.what();
  const fs::path fifo = dir.path / "pipe.csv";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_FALSE(mio::read_numeric_csv(fifo.string(), {"x", "y"}, {"m", "m"}, &rows, &e));  // no hang
  EXPECT_NE(e.message.find("FIFO"), std::string::npos) << e.what();
  EXPECT_FALSE(mio::read_numeric_csv(dir.path.string(), {"x", "y"}, {"m", "m"}, &rows, &e));
  EXPECT_NE(e.message.find("directory"), std::string::npos) << e.what();
  std::ofstream(dir.path / "long.csv") << "x,y\n" << std::string(mio::kMaxCsvLine + 1, '1') << ",0\n";
  EXPECT_FALSE(mio::read_numeric_csv((dir.path / "long.csv").string(), {"x", "y"}, {"m", "m"}, &rows, &e));
  EXPECT_EQ(e.line, 2);
  EXPECT_NE(e.message.find("longer than"), std::string::npos) << e.what();
  std::ofstream(dir.path / "nul.csv") << "x,y\n0,0\n1" << '\0' << ",0\n";
  EXPECT_FALSE(mio::read_numeric_csv((dir.path / "nul.csv").string(), {"x", "y"}, {"m", "m"}, &rows, &e));
  EXPECT_EQ(e.line, 3);
  // A good file still reads.
  std::ofstream(dir.path / "ok.csv") << "x,y\n0,0\n0.001,0\n";
  EXPECT_TRUE(mio::read_numeric_csv((dir.path / "ok.csv").string(), {"x", "y"}, {"m", "m"}, &rows, &e)) << e.what();
  EXPECT_EQ(rows.size(), 2u);
}

TEST(Hardening, ScenarioFileMustBeARegularFile) {
  mio::Scenario s;
  mio::ScenarioError e;
  EXPECT_FALSE(mio::load_scenario("/dev/zero", &s, &e));
  EXPECT_NE(e.message.find("device"), std::string::npos) << e.what();
}

// --- Outputs ------------------------------------------------------------------

TEST(Hardening, OutputPathRefusesDevicesFifosLinksDirectoriesAndInputs) {
  TempDir dir;
  std::string error;
  const fs::path scenario = dir.path / "s.toml";
  std::ofstream(scenario) << kBase;
  EXPECT_FALSE(mio::check_output_path("/dev/null", {}, &error));
  EXPECT_NE(error.find("device"), std::string::npos) << error;
  const fs::path fifo = dir.path / "f.h5";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_FALSE(mio::check_output_path(fifo.string(), {}, &error));
  const fs::path link = dir.path / "l.h5";
  fs::create_symlink(scenario, link);
  EXPECT_FALSE(mio::check_output_path(link.string(), {}, &error));
  EXPECT_NE(error.find("symbolic link"), std::string::npos) << error;
  EXPECT_FALSE(mio::check_output_path(dir.path.string(), {}, &error));
  EXPECT_FALSE(mio::check_output_path(scenario.string(), {scenario.string()}, &error));
  EXPECT_NE(error.find("input"), std::string::npos) << error;
  const fs::path hard = dir.path / "hard.h5";  // another name of the same file
  fs::create_hard_link(scenario, hard);
  EXPECT_FALSE(mio::check_output_path(hard.string(), {scenario.string()}, &error));
  EXPECT_FALSE(mio::check_output_path((dir.path / "no/such/x.h5").string(), {}, &error));
  EXPECT_TRUE(mio::check_output_path((dir.path / "new.h5").string(), {scenario.string()}, &error)) << error;
  EXPECT_FALSE(fs::exists(dir.path / "new.h5"));  // asking creates nothing
  // write_archive itself refuses the same targets and leaves them as they were.
  mio::Archive a;
  EXPECT_FALSE(mio::write_archive(fifo.string(), a, &error));
  struct stat st {};
  ASSERT_EQ(lstat(fifo.c_str(), &st), 0);
  EXPECT_TRUE(S_ISFIFO(st.st_mode));
  ASSERT_EQ(lstat(link.c_str(), &st), 0);
  EXPECT_TRUE(S_ISLNK(st.st_mode));
}

TEST(Hardening, StalePartialsOfDeadProcessesAreRemovedOnTheNextWrite) {
  TempDir dir;
  const pid_t child = fork();
  if (child == 0) _exit(0);
  int status = 0;
  waitpid(child, &status, 0);  // reaped: its pid names no process now
  const fs::path target = dir.path / "run.h5";
  const fs::path dead = dir.path / ("run.h5.partial-" + std::to_string(child));
  const fs::path alive = dir.path / ("run.h5.partial-" + std::to_string(getppid()));
  const fs::path other = dir.path / ("other.h5.partial-" + std::to_string(child));
  for (const auto& p : {dead, alive, other}) std::ofstream(p) << "x";
  EXPECT_EQ(mio::remove_stale_partials(target.string()), 1);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(alive));  // its process lives
  EXPECT_TRUE(fs::exists(other));  // another archive's
}

TEST(Hardening, ValidateArchiveNamesTheInconsistentDataset) {
  mio::Archive a;
  marangoni::solvers::PlantState s;
  a.series.append(s);
  s.time = 0.01;
  a.series.append(s);
  std::string error;
  EXPECT_TRUE(mio::validate_archive(a, &error)) << error;
  mio::Archive short_series = a;
  short_series.series.droplet_position.pop_back();
  EXPECT_FALSE(mio::validate_archive(short_series, &error));
  EXPECT_NE(error.find("/timeseries/droplet_position"), std::string::npos) << error;
  mio::Archive nan = a;
  nan.series.temperature[1] = std::nan("");
  EXPECT_FALSE(mio::validate_archive(nan, &error));
  EXPECT_NE(error.find("/timeseries/temperature"), std::string::npos) << error;
  mio::Archive mpc = a;
  mpc.datasets["mpc/s"] = {{2}, {0.0, 0.0}, "m"};
  EXPECT_FALSE(mio::validate_archive(mpc, &error));
  EXPECT_NE(error.find("/mpc/path"), std::string::npos) << error;
  mio::Archive snaps = a;
  snaps.snapshots.x = {0, 1};
  snaps.snapshots.y = {0, 1};
  snaps.snapshots.time = {0};
  snaps.snapshots.temperature = {0, 0, 0};
  EXPECT_FALSE(mio::validate_archive(snaps, &error));
  EXPECT_NE(error.find("/snapshots/temperature"), std::string::npos) << error;
}

// --- Time as whole steps ---------------------------------------------------------

TEST(Hardening, StepClockGivesExactMultiplesWhereTheSumDrifts) {
  marangoni::solvers::StepClock clock;
  double sum = 0.0;
  for (int k = 0; k < 500; ++k) {
    EXPECT_EQ(clock.after(0.01), double(k + 1) * 0.01);
    clock.advance(0.01);
    sum += 0.01;
  }
  EXPECT_EQ(clock.now(), 5.0);
  EXPECT_NE(sum, 5.0);  // the old way: 4.999999999999938
}

// [on, off) counted in plant steps: with dt = 10 ms, on = 1 s and off = 5 s the
// laser fires for the 400 steps that start at t = 1.00, ..., 4.99 s.
TEST(Hardening, PowerWindowEdgesFallOnWholeSteps) {
  mio::Scenario s = load(edit(edit("duration = 1.0", "duration = 6.0"), "position = [0.0, 0.0]",
                              "position = [0.0, 0.0]\non = 1.0\noff = 5.0"));
  marangoni::solvers::Plant plant = mio::make_plant(s);
  auto program = mio::make_program(s);
  double first_on = -1.0, last_on = -1.0;
  int lit = 0;
  marangoni::mpc::SimulationOptions o;
  o.duration = s.duration;
  o.observe = [&](const marangoni::solvers::Plant& p) {
    // laser_power is the command that the step starting at this time fires.
    if (p.state().laser_power > 0.0) {
      ++lit;
      if (first_on < 0.0) first_on = p.state().time;
      last_on = p.state().time;
    }
  };
  const auto summary = marangoni::mpc::simulate(plant, *program, o);
  EXPECT_EQ(summary.steps, 600);
  EXPECT_EQ(first_on, 1.0);
  EXPECT_EQ(lit, 400);
  EXPECT_NEAR(last_on, 4.99, 1e-12);
  EXPECT_EQ(plant.state().time, 6.0);
}

// --- The non-finite guard ---------------------------------------------------------

TEST(Hardening, NonFiniteStateStopsTheRunAtTheStepItAppears) {
  // Past the scenario's ranges on purpose: a droplet of 1e-300 kg under the
  // laser accelerates to infinity within a step.
  marangoni::solvers::LiquidProperties liquid{997.0, 4186.0, 0.6, 1.4e-3, 70.7};
  marangoni::solvers::LaserBeam beam;
  beam.radius = 1e-3;
  marangoni::solvers::DropletParameters droplet;
  droplet.mass = 1e-300;
  droplet.thermal_gain = -1.0;
  droplet.drag = 1e-300;
  marangoni::solvers::PlantOptions po;
  po.step = 0.01;
  marangoni::solvers::PlantState initial;
  initial.droplet.position = Vec2(1e-3, 0.0);
  marangoni::solvers::Plant plant(po, {}, droplet,
                                  std::make_unique<marangoni::solvers::PulseSumModel>(liquid, beam),
                                  initial);
  marangoni::mpc::FixedSpotProgram program(Vec2::Zero(), {0.4, 0.0, 1e300});
  marangoni::mpc::SimulationOptions o;
  o.duration = 1.0;
  const auto summary = marangoni::mpc::simulate(plant, program, o);
  EXPECT_EQ(summary.termination, marangoni::mpc::SimulationSummary::Termination::kNonFinite);
  EXPECT_LT(summary.steps, 100);
  EXPECT_NE(summary.message.find("non-finite"), std::string::npos) << summary.message;
}

}  // namespace

namespace {

// --- Bytes toml++ 3.3 mis-handles (tests/fuzz/crashes/) ----------------------

TEST(Hardening, NonAsciiInCommentsAndOneLineStringsIsKeptElsewhereRefused) {
  // "§" and "µ" in a comment and in a one-line string: accepted, the text kept.
  mio::Scenario s;
  mio::ScenarioError e;
  const std::string ok = edit("[program]", "[meta]\nname = \"1 \xc2\xb5m\"  # \xc2\xa7" "4.5\n\n[program]");
  ASSERT_TRUE(mio::parse_scenario(ok, "ok.toml", &s, &e)) << e.what();
  EXPECT_EQ(s.name, "1 \xc2\xb5m");
  // Bare, after a value, or in a multi-line string: refused with the line.
  const auto bare = reject(edit("density = 997.0", "density = 997.0\xc2\xa1"));
  EXPECT_EQ(bare.line, 2);
  EXPECT_NE(bare.message.find("non-ASCII byte 0xc2"), std::string::npos) << bare.what();
  const auto multi = reject(edit("[program]", "[meta]\ndescription = \"\"\"a\n\xcc\xaa\"\"\"\n\n[program]"));
  EXPECT_NE(multi.message.find("multi-line string"), std::string::npos) << multi.what();
  // Control characters anywhere, and a one-line string that does not close.
  const auto nul = reject(edit("density = 997.0", std::string("density = 997.0 #\0x", 18)));
  EXPECT_NE(nul.message.find("control byte 0x00"), std::string::npos) << nul.what();
  const auto open = reject(edit("[program]", "[meta]\nname = 'abc\n\n[program]"));
  EXPECT_NE(open.message.find("does not close on its line"), std::string::npos) << open.what();
}

TEST(Hardening, EveryScenarioReproducerOfTheFuzzerIsRefusedCleanly) {
  const fs::path crashes = fs::path(MARANGONI_SOURCE_DIR) / "tests/fuzz/crashes";
  int n = 0;
  for (const auto& f : fs::directory_iterator(crashes)) {
    if (f.path().filename().string().rfind("scenario-", 0) != 0) continue;
    std::ifstream in(f.path(), std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    mio::Scenario s;
    mio::ScenarioError e;
    if (mio::parse_scenario(text, f.path().string(), &s, &e)) {
      // Accepted ones must survive the round trip (the control-character case).
      mio::Scenario back;
      EXPECT_TRUE(mio::parse_scenario(mio::to_toml(s), f.path().string(), &back, &e)) << e.what();
      EXPECT_TRUE(back == s) << f.path();
    }
    ++n;
  }
  EXPECT_GE(n, 8);
}

}  // namespace

namespace {

// --- From the review --------------------------------------------------------------

TEST(Hardening, AnIntegerTooLargeForADoubleIsRefusedNotRead) {
  // 2^53 + 1 has no exact double: toml++ gives none (reading it was UB).
  const auto e = reject(edit("density = 997.0", "density = 9007199254740993"));
  EXPECT_EQ(e.key, "liquid.density") << e.what();
  EXPECT_NE(e.message.find("too large an integer"), std::string::npos) << e.what();
}

TEST(Hardening, AByteOrderMarkIsAccepted) {
  mio::Scenario s;
  mio::ScenarioError e;
  EXPECT_TRUE(mio::parse_scenario("\xEF\xBB\xBF" + std::string(kBase), "bom.toml", &s, &e)) << e.what();
  EXPECT_EQ(s.liquid.density, 997.0);
}

TEST(Hardening, APathTooLongToSampleAndAHorizonOfTooManyStepsAreRefused) {
  // 2e7 samples of 0.05 mm = 1 km; a zig-zag of 100001 corners across 20 mm is 2 km.
  std::string points = "[";
  for (int i = 0; i <= 100000; ++i) points += i % 2 ? "[0.009, 0.009], " : "[-0.009, -0.009], ";
  points += "[0.0, 0.0]]";
  const std::string mpc = "[path]\npoints = " + points + "\n\n[mpc]\nhorizon = 1.0\nstep = 0.03\n";
  const auto many = reject(edit("[program]\ntype = \"fixed\"\nposition = [0.0, 0.0]\n", mpc));
  EXPECT_EQ(many.key, "path.points") << many.what();
  const std::string fine = "[path]\npoints = [[-5e-3, 0.0], [5e-3, 0.0]]\n\n[mpc]\nhorizon = 100.0\nstep = 1e-4\n";
  const auto steps = reject(edit(edit("duration = 1.0", "duration = 200.0"),
                                 "[program]\ntype = \"fixed\"\nposition = [0.0, 0.0]\n", fine));
  EXPECT_EQ(steps.key, "mpc.step") << steps.what();  // 1e6 prediction steps > 1e5
}

TEST(Hardening, APlantedTemporaryNameIsNotFollowed) {
  TempDir dir;
  const fs::path victim = dir.path / "victim.txt";
  std::ofstream(victim) << "precious";
  const fs::path target = dir.path / "run.h5";
  fs::create_symlink(victim, dir.path / ("run.h5.partial-" + std::to_string(getpid())));
  mio::Archive a;
  marangoni::solvers::PlantState s;
  a.series.append(s);
  std::string error;
  ASSERT_TRUE(mio::write_archive(target.string(), a, &error)) << error;
  std::ifstream in(victim);
  std::string text;
  in >> text;
  EXPECT_EQ(text, "precious");
  EXPECT_FALSE(fs::is_symlink(target));
}

}  // namespace

// Scenario files: presets load and round-trip; every class of bad input is
// rejected with the file, line, key and the allowed range.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>

#include "marangoni/io/scenario.h"
#include "test_util.h"

namespace mio = marangoni::io;
namespace fs = std::filesystem;

namespace {

const std::string kScenarios = std::string(MARANGONI_SOURCE_DIR) + "/scenarios";

std::vector<std::string> presets() {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(kScenarios))
    if (e.path().extension() == ".toml") out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

TEST(Scenario, EveryPresetLoadsAndSavingThenLoadingIsTheIdentity) {
  const auto files = presets();
  ASSERT_GE(files.size(), 6u);
  for (const auto& f : files) {
    mio::Scenario s, back;
    mio::ScenarioError e;
    ASSERT_TRUE(mio::load_scenario(f, &s, &e)) << e.what();
    const std::string text = mio::to_toml(s);
    // Parsed as if it sat where the preset sits (a CSV program's path is relative).
    ASSERT_TRUE(mio::parse_scenario(text, f, &back, &e)) << e.what() << "\n" << text;
    EXPECT_TRUE(back == s) << f;
    EXPECT_EQ(mio::to_toml(back), text);
  }
}

// A valid base scenario; each bad case edits one line of it.
const char* kBase = marangoni::testing::kFixedSpotScenario;

std::string edit(const std::string& from, const std::string& to) {
  std::string s = kBase;
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

// The same scenario closed by the MPC along a straight path.
std::string mpc_base() {
  return edit("[program]\ntype = \"fixed\"\nposition = [0.0, 0.0]\n",
              "[path]\npoints = [[-5e-3, 0.0], [5e-3, 0.0]]\n\n[mpc]\nhorizon = 1.0\nstep = 0.03\n");
}
std::string mpc_edit(const std::string& from, const std::string& to) {
  std::string s = mpc_base();
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

struct BadCase {
  const char* name;
  std::string text;
  const char* key;
  int line;
  const char* says;  // a fragment the message must contain
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.name; }

class BadScenario : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadScenario, IsRejectedWithFileLineKeyAndRange) {
  const BadCase& c = GetParam();
  mio::Scenario s;
  mio::ScenarioError e;
  ASSERT_FALSE(mio::parse_scenario(c.text, "bad.toml", &s, &e)) << c.name;
  EXPECT_EQ(e.file, "bad.toml");
  EXPECT_EQ(e.key, c.key) << e.what();
  EXPECT_EQ(e.line, c.line) << e.what();
  EXPECT_NE(e.message.find(c.says), std::string::npos) << e.what();
  EXPECT_EQ(e.what().rfind("bad.toml:" + std::to_string(c.line) + ": ", 0), 0u) << e.what();
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BadScenario,
    ::testing::Values(
        BadCase{"typo", edit("mass = 1.66e-5", "mas = 1.66e-5"), "droplet.mas", 9, "unknown key (did you mean 'mass'?)"},
        BadCase{"extra_key", edit("drag = 1.27e-5", "drag = 1.27e-5\ncolour = 1"), "droplet.colour", 12, "unknown key (allowed in [droplet]"},
        BadCase{"unknown_section", std::string(kBase) + "[outputs]\nsnapshot_interval = 1.0\n", "outputs", 29, "unknown key"},
        BadCase{"missing", edit("drag = 1.27e-5\n", ""), "droplet.drag", 8, "required key is missing"},
        BadCase{"zero_radius", edit("radius = 1.0e-3", "radius = 0.0"), "laser.radius", 16, "out of range: must be in [1e-07, 1]"},
        BadCase{"negative_mass", edit("mass = 1.66e-5", "mass = -1.0"), "droplet.mass", 9, "out of range: must be in [1e-15, 1000]"},
        BadCase{"zero_conductivity", edit("conductivity = 0.6", "conductivity = 0"), "liquid.conductivity", 4, "out of range: must be in [1e-06, 10000]"},
        BadCase{"negative_step", edit("step = 0.01", "step = -0.01"), "time.step", 24, "in (0, 1]"},
        BadCase{"nan", edit("density = 997.0", "density = nan"), "liquid.density", 2, "finite"},
        BadCase{"laser_outside", edit("position = [0.0, 0.0]", "position = [0.02, 0.0]"), "program.position", 28, "outside the domain"},
        BadCase{"droplet_outside", edit("position = [0.0, 3e-3]", "position = [0.0, 3.0]"), "droplet.position", 12, "outside the domain"},
        BadCase{"line_leaves", edit("type = \"fixed\"\nposition = [0.0, 0.0]", "type = \"line\"\nstart = [0.0, 0.0]\nvelocity = [0.05, 0.0]"), "program.velocity", 29, "outside the domain"},
        BadCase{"wrong_type", edit("duration = 1.0", "duration = \"long\""), "time.duration", 23, "must be a number"},
        BadCase{"bad_choice", edit("type = \"fixed\"", "type = \"circle\""), "program.type", 27, "must be one of"},
        BadCase{"power_above_max", edit("position = [0.0, 0.0]", "position = [0.0, 0.0]\npower = 1.0"), "program.power", 29, "at most laser.max_power"},
        BadCase{"bad_toml", edit("[time]", "[time"), "", 22, "not valid TOML"},
        BadCase{"fe_element_too_large", edit("[program]", "[thermal]\nmodel = \"fe\"\nelement_size = 0.5\n\n[program]"), "thermal.element_size", 28, "larger than half the domain"},
        BadCase{"fe_key_on_pulse_sum", edit("[program]", "[thermal]\nelement_size = 1e-3\n\n[program]"), "thermal.element_size", 27, "applies only with thermal.model = \"fe\""},
        BadCase{"mpc_and_program", std::string(kBase) + "[mpc]\nhorizon = 1.0\nstep = 0.03\n", "program", 26, "either [program]"},
        BadCase{"path_without_mpc", std::string(kBase) + "[path]\npoints = [[0.0, 0.0], [1e-3, 0.0]]\n", "path", 29, "applies only with an [mpc] section"},
        BadCase{"mpc_step_above_horizon", mpc_edit("step = 0.03", "step = 2.0"), "mpc.step", 31, "at most mpc.horizon"},
        BadCase{"fillet_does_not_fit", mpc_edit("points = [[-5e-3, 0.0], [5e-3, 0.0]]", "points = [[-5e-3, 0.0], [0.0, 0.0], [0.0, 5e-3]]\nfillet_radius = 0.01"), "path.fillet_radius", 28, "does not fit"},
        BadCase{"path_outside", mpc_edit("[5e-3, 0.0]]", "[0.05, 0.0]]"), "path.points", 27, "outside the domain"},
        BadCase{"pulses_with_direct", mpc_edit("step = 0.03", "step = 0.03\npulses = 3"), "mpc.pulses", 32, "applies only with mpc.strategy = \"analytical\""},
        BadCase{"bad_poll", mpc_base() + "\n[mpc.search]\npoll = \"3N\"\n", "mpc.search.poll", 34, "must be one of"},
        BadCase{"hardware_axes", std::string(kBase) + "[hardware]\naxes = \"XX\"\n", "hardware.axes", 30, "two different controller axes"},
        BadCase{"hardware_laser", std::string(kBase) + "[hardware]\nlaser = \"co2\"\n", "hardware.laser", 30, "must be one of"},
        BadCase{"mpc_typo", mpc_edit("horizon = 1.0", "horizon = 1.0\nlateral_wieght = 1.0"), "mpc.lateral_wieght", 31, "unknown key"}),
    [](const auto& param_info) { return std::string(param_info.param.name); });

TEST(Scenario, BadCsvProgramNamesTheCsvFileAndRow) {
  const fs::path dir = fs::temp_directory_path() / ("marangoni_csv_" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "track.csv") << "t,x,y,power\n0,0,0,0.4\n1,0.001,0,0.4\n0.5,0.002,0,0.4\n";
  std::ofstream(dir / "s.toml") << edit("type = \"fixed\"\nposition = [0.0, 0.0]",
                                        "type = \"csv\"\nfile = \"track.csv\"");
  mio::Scenario s;
  mio::ScenarioError e;
  ASSERT_FALSE(mio::load_scenario((dir / "s.toml").string(), &s, &e));
  EXPECT_EQ(e.key, "program.file");
  EXPECT_NE(e.message.find("track.csv:4: column 't'"), std::string::npos) << e.what();
  EXPECT_NE(e.message.find("strictly increase"), std::string::npos) << e.what();
  fs::remove_all(dir);
}

// The command line: bad input exits 2, names the key, and writes nothing.
TEST(Scenario, SimulateRejectsBadScenarioWithExitCode2AndWritesNothing) {
  const fs::path dir = fs::temp_directory_path() / ("marangoni_cli_" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "bad.toml") << edit("radius = 1.0e-3", "radus = 1.0e-3");
  const auto out = dir / "out.h5";
  const auto r = marangoni::testing::run_command(std::string(MARANGONI_BINARY) + " simulate " +
                                                 (dir / "bad.toml").string() + " -o " + out.string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.toml:16: laser.radus: unknown key"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_NE(e.path().extension(), ".h5");
  const auto cli = marangoni::testing::run_command(std::string(MARANGONI_BINARY) + " simulate");
  EXPECT_EQ(cli.exit_code, 2) << cli.output;
  const auto missing_dir = marangoni::testing::run_command(
      std::string(MARANGONI_BINARY) + " simulate " + kScenarios + "/exp3_classical.toml -o /nonexistent/x.h5");
  EXPECT_EQ(missing_dir.exit_code, 2) << missing_dir.output;
  fs::remove_all(dir);
}

TEST(Scenario, OpenAndClosedLoopCommandsRefuseTheOtherKind) {
  const std::string bin = MARANGONI_BINARY;
  const auto a = marangoni::testing::run_command(bin + " mpc " + kScenarios + "/exp3_classical.toml -o /tmp/never.h5");
  EXPECT_EQ(a.exit_code, 2) << a.output;
  EXPECT_NE(a.output.find("has no [mpc] section"), std::string::npos) << a.output;
  const auto b = marangoni::testing::run_command(bin + " simulate " + kScenarios + "/sec4_4_pulse_sum_mpc.toml -o /tmp/never.h5");
  EXPECT_EQ(b.exit_code, 2) << b.output;
  EXPECT_NE(b.output.find("use marangoni mpc"), std::string::npos) << b.output;
  const auto c = marangoni::testing::run_command(bin + " budget " + kScenarios + "/exp3_classical.toml");
  EXPECT_EQ(c.exit_code, 2) << c.output;
  EXPECT_FALSE(fs::exists("/tmp/never.h5"));
}

}  // namespace

namespace {
// The MPC base with the robot's dynamics and an [ocp] table (seed §4.3).
std::string ocp_base(const std::string& ocp_lines) {
  std::string s = mpc_base();
  const auto at = s.find("[path]");
  s.insert(at, "[gantry]\ndynamics = true\nmass = 1.0\nfriction = 10.0\ngain = 10.0\nmax_current = 1.0\n"
               "max_speed = 0.5\n\n");
  return s + "\n[ocp]\n" + ocp_lines;
}
}  // namespace

TEST(Scenario, OcpTableIsValidatedKeyByKey) {
  mio::Scenario s;
  mio::ScenarioError e;
  ASSERT_TRUE(mio::parse_scenario(ocp_base("final_velocity = \"zero\"\n"), "ocp.toml", &s, &e)) << e.what();
  EXPECT_TRUE(s.has_ocp);
  EXPECT_TRUE(s.ocp.final_velocity_zero);
  EXPECT_EQ(s.ocp.target, marangoni::solvers::Vec2(5e-3, 0.0));  // the path's end
  EXPECT_EQ(s.ocp.max_laser_travel, s.beam.radius);  // default r_L
  EXPECT_EQ(s.ocp.power, s.max_power);
  struct Case {
    std::string text, key, says;
  };
  const std::vector<Case> cases{
      {ocp_base("target = [1.0, 0.0]\n"), "ocp.target", "outside the domain"},
      {ocp_base("target = [0.0, 3e-3]\n"), "ocp.target", "coincides with droplet.position"},
      {ocp_base("min_final_time = 5.0\nmax_final_time = 1.0\n"), "ocp.max_final_time", "infeasible"},
      {ocp_base("final_velocity = \"slow\"\n"), "ocp.final_velocity", "must be one of"},
      {ocp_base("nodes = 1\n"), "ocp.nodes", "[2, 2000]"},
      {ocp_base("nodez = 10\n"), "ocp.nodez", "unknown key"},
      {ocp_base("max_laser_travel = -1.0\n"), "ocp.max_laser_travel", "out of range"},
      {mpc_base() + "\n[ocp]\n", "ocp.final_velocity", "gantry.dynamics = true"},
      {std::string(kBase) + "[ocp]\n", "ocp.final_velocity", "needs an [mpc] section"},
  };
  for (const Case& c : cases) {
    mio::Scenario bad;
    ASSERT_FALSE(mio::parse_scenario(c.text, "ocp.toml", &bad, &e)) << c.key;
    EXPECT_EQ(e.key, c.key) << e.what();
    EXPECT_GT(e.line, 0) << e.what();
    EXPECT_NE(e.message.find(c.says), std::string::npos) << e.what();
  }
}

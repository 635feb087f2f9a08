// The path suite (README "Path following"): every case of mpc/path_library.h
// on each base scenario, under each condition, with the scenario's own
// parametrisation and the seed's single x_L side by side; one JSON line per
// run on stdout (bench/report_tracking.py turns them into results/tracking.md).
//
//   marangoni_bench_tracking [--filter substring] [--conditions nominal,mismatch+noise]
//                            [--single] [--limit seconds] [--deadline fraction]
//                            [--box xmin,ymin,xmax,ymax] [--case name]... [--list] scenario.toml...
//
// --box (mm) is the box the suite's paths are placed in (io::suite_box): by
// default the rectangle domain; a disc or mesh domain (the real dish) needs it.
// --case runs only the cases of that exact name (repeatable; with --filter, both apply).
// --list prints the (selected) cases, "name class" a line in the suite's order, and runs none.
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "marangoni/io/scenario.h"
#include "marangoni/io/tracking_suite.h"
#include "marangoni/kernels/parallel_for.h"
#include "marangoni/mpc/path_library.h"

using namespace marangoni;

int main(int argc, char** argv) {
  std::string filter, conditions = "nominal,mismatch+noise";
  bool with_single = false, list = false;
  std::string write_dir;  // also write each run's scenario there (for marangoni mpc)
  double limit = 40.0, deadline = -1.0;
  std::optional<solvers::Box> box;
  std::vector<std::string> cases;
  std::vector<std::string> scenarios;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--filter" && i + 1 < argc) filter = argv[++i];
    else if (a == "--conditions" && i + 1 < argc) conditions = argv[++i];
    else if (a == "--single") with_single = true;
    else if (a == "--list") list = true;
    else if (a == "--case" && i + 1 < argc) cases.push_back(argv[++i]);
    else if (a == "--write" && i + 1 < argc) write_dir = argv[++i];
    else if (a == "--deadline" && i + 1 < argc) deadline = std::stod(argv[++i]);
    else if (a == "--limit" && i + 1 < argc) limit = std::stod(argv[++i]);
    else if (a == "--box" && i + 1 < argc) {
      std::string error;
      if (!io::parse_box_mm(argv[++i], &box.emplace(), &error)) {
        std::fprintf(stderr, "--box: %s\n", error.c_str());
        return 2;
      }
    }
    else scenarios.push_back(a);
  }
  if (scenarios.empty()) {
    std::fprintf(stderr, "usage: %s [--filter s] [--conditions a,b] [--single] [--limit s] [--box xmin,ymin,xmax,ymax] [--case name] [--list] scenario.toml...\n", argv[0]);
    return 2;
  }
  for (const std::string& file : scenarios) {
    io::Scenario base;
    io::ScenarioError error;
    if (!io::load_scenario(file, &base, &error)) {
      std::fprintf(stderr, "%s\n", error.what().c_str());
      return 2;
    }
    solvers::Box suite_box;
    if (std::string why; !io::suite_box(base, box, &suite_box, &why)) {
      std::fprintf(stderr, "%s: %s\n", file.c_str(), why.c_str());
      return 2;
    }
    if (deadline >= 0.0) base.mpc.deadline = deadline;  // 0: none (reproducible runs)
    std::vector<std::pair<std::string, io::Scenario>> variants{{"blocks", base}};
    if (base.mpc.parametrisation != mpc::ControlParametrisation::kBlocks) variants[0].first = "single";
    if (with_single && base.mpc.parametrisation == mpc::ControlParametrisation::kBlocks) {
      io::Scenario single = base;
      single.mpc.parametrisation = mpc::ControlParametrisation::kSingle;
      // The seed's x_L is on for T_MPC ((4.51), the direct strategy).
      variants.push_back({"single", single});
    }
    for (const mpc::PathCase& c : mpc::path_suite(suite_box, 1)) {
      if (!filter.empty() && c.name.find(filter) == std::string::npos && c.path_class.find(filter) == std::string::npos)
        continue;
      if (!cases.empty() && std::find(cases.begin(), cases.end(), c.name) == cases.end()) continue;
      if (list) {
        std::printf("%s %s\n", c.name.c_str(), c.path_class.c_str());
        continue;
      }
      for (const io::TrackingCondition& cond : io::tracking_conditions()) {
        if (conditions.find(cond.name) == std::string::npos) continue;
        for (const auto& [label, scenario] : variants) {
          if (!write_dir.empty()) {
            const std::string out = fmt::format("{}/{}_{}_{}_{}.toml", write_dir, base.name, c.name, cond.name, label);
            if (std::FILE* f = std::fopen(out.c_str(), "w")) {
              std::fputs(io::to_toml(io::tracking_case_scenario(scenario, c, cond, limit)).c_str(), f);
              std::fclose(f);
            }
            continue;
          }
          const io::TrackingCaseResult r = io::run_tracking_case(scenario, c, cond, limit);
          std::printf("%s\n", fmt::format(
              R"({{"scenario": "{}", "model": "{}", "parametrisation": "{}", "case": "{}", "class": "{}", )"
              R"("condition": "{}", "passed": {}, "reached_end": {}, "left_dish": {}, "lost": {}, )"
              R"("max_abs_n": {:.6g}, "approached": {}, "approach_s": {:.6g}, "start_offset": {:.6g}, "time": {:.6g}, )"
              R"("mean_speed": {:.6g}, "solves": {}, "fitted_fraction": {:.6g}, "deadline_fraction": {:.6g}, )"
              R"("median_solve": {:.6g}, "max_solve": {:.6g}, "wall_time": {:.6g}, "threads": {}, "deadline": {:.6g}}})",
              file, io::thermal_model_label(base), label,
              r.name, r.path_class, r.condition, r.passed(), r.reached_end, r.left_dish, r.lost, r.max_abs_n,
              r.approached, r.approach_s, r.start_offset, r.time, r.mean_speed, r.solves, r.fitted_fraction,
              r.deadline_fraction, r.median_solve, r.max_solve, r.wall_time,
              r.threads, scenario.mpc.deadline).c_str());
          std::fflush(stdout);
        }
      }
    }
  }
  return 0;
}

#include "marangoni/io/tracking_suite.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>

#include <fmt/format.h>

#include "marangoni/mpc/simulation.h"

namespace marangoni::io {

std::string thermal_model_label(const Scenario& s) {
  switch (s.thermal_model) {
    case ThermalModelType::kPulseSum: return "pulse sum";
    case ThermalModelType::kSpectral: return "spectral";
    case ThermalModelType::kModal: return "modal";
    case ThermalModelType::kFe:
      if (s.domain_shape == DomainShape::kRectangle) return "fe";
      return s.fe_local_forecast ? "fe (local forecast)" : "fe (cholmod forecast)";
  }
  return "?";
}

bool parse_box_mm(std::string_view text, solvers::Box* out, std::string* error) {
  std::vector<double> v;
  bool ok = true;
  for (std::size_t from = 0; ok && from <= text.size();) {
    const std::size_t comma = std::min(text.find(',', from), text.size());
    std::string_view item = text.substr(from, comma - from);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
    double x = 0.0;
    const auto [end, ec] = std::from_chars(item.data(), item.data() + item.size(), x);
    ok = !item.empty() && ec == std::errc() && end == item.data() + item.size() && std::isfinite(x);
    v.push_back(x);
    from = comma + 1;
  }
  if (!ok || v.size() != 4) {
    *error = fmt::format("box '{}': expected xmin,ymin,xmax,ymax in mm (four finite numbers)", text);
    return false;
  }
  if (!(v[0] < v[2]) || !(v[1] < v[3])) {
    *error = fmt::format("box '{}': needs xmin < xmax and ymin < ymax", text);
    return false;
  }
  out->lower = Vec2(v[0] * 1e-3, v[1] * 1e-3);
  out->upper = Vec2(v[2] * 1e-3, v[3] * 1e-3);
  return true;
}

bool suite_box(const Scenario& s, const std::optional<solvers::Box>& box, solvers::Box* out, std::string* error) {
  if (!box) {
    if (s.domain_shape != DomainShape::kRectangle) {
      *error = fmt::format(
          "a {} domain needs the path suite's box (e.g. --box -8,-6,8,6 in mm): its bounding box "
          "[{:g}, {:g}] x [{:g}, {:g}] mm is the whole dish, not where the paths belong",
          s.domain_shape == DomainShape::kDisc ? "disc" : "mesh", 1e3 * s.domain.lower.x(), 1e3 * s.domain.upper.x(),
          1e3 * s.domain.lower.y(), 1e3 * s.domain.upper.y());
      return false;
    }
    *out = s.domain;
    return true;
  }
  const solvers::Box& b = *box;
  const Vec2 size = b.upper - b.lower;
  const std::string where = fmt::format("[{:g}, {:g}] x [{:g}, {:g}] mm", 1e3 * b.lower.x(), 1e3 * b.upper.x(),
                                        1e3 * b.lower.y(), 1e3 * b.upper.y());
  if (!b.lower.allFinite() || !b.upper.allFinite() || size.x() < kSuiteBoxWidth * (1.0 - 1e-12) ||
      size.y() < kSuiteBoxHeight * (1.0 - 1e-12)) {
    *error = fmt::format("the path suite's box {} is smaller than the {:g} x {:g} mm the suite is sized for", where,
                         1e3 * kSuiteBoxWidth, 1e3 * kSuiteBoxHeight);
    return false;
  }
  constexpr double kProbe = 0.25e-3;  // m
  const int nx = int(std::ceil(size.x() / kProbe)), ny = int(std::ceil(size.y() / kProbe));
  for (int i = 0; i <= nx; ++i) {
    for (int j = 0; j <= ny; ++j) {
      const Vec2 p = b.lower + Vec2(size.x() * i / nx, size.y() * j / ny);
      if (!in_domain(s, p)) {
        *error = fmt::format("the path suite's box {} leaves the domain at ({:.3f}, {:.3f}) mm", where,
                             1e3 * p.x(), 1e3 * p.y());
        return false;
      }
    }
  }
  *out = b;
  return true;
}

std::vector<TrackingCondition> tracking_conditions() {
  TrackingCondition off;
  off.name = "mismatch+noise";
  off.gain_scale = 0.8;    // b_D: the model underestimates the push by 20 %
  off.drag_scale = 1.2;    // c_D: and overestimates the drag by 20 %
  off.radius_scale = 1.2;  // r_L: and the spot's radius by 20 %
  off.position_noise = 0.05e-3;
  return {TrackingCondition{}, off};
}

bool TrackingCaseResult::passed() const {
  constexpr double kMaxN = 1e-3, kRejoin = 3e-3;
  const bool rejoined = approached && (start_offset <= kMaxN || approach_s <= kRejoin);
  return reached_end && !left_dish && !lost && max_abs_n <= kMaxN && rejoined;
}

Scenario tracking_case_scenario(const Scenario& base, const mpc::PathCase& path_case,
                                const TrackingCondition& condition, double time_limit) {
  Scenario s = base;
  s.name = base.name + "/" + path_case.name + "/" + condition.name;
  s.path.points = path_case.waypoints;
  s.path.file.clear();
  s.path.fillet_radius = path_case.fillet_radius;
  s.droplet_position = path_case.start;
  s.droplet_velocity = Vec2::Zero();
  s.gantry_position_given = false;  // the laser starts dark on the droplet
  s.duration = time_limit;
  s.mpc.has_mismatch = condition.drag_scale != 1.0 || condition.gain_scale != 1.0 ||
                       condition.radius_scale != 1.0 || condition.position_noise > 0.0;
  s.mpc.drag_scale = condition.drag_scale;
  s.mpc.gain_scale = condition.gain_scale;
  s.mpc.radius_scale = condition.radius_scale;
  s.mpc.position_noise = condition.position_noise;
  s.mpc.noise_seed = condition.seed;
  return s;
}

TrackingCaseResult run_tracking_case(const Scenario& base, const mpc::PathCase& path_case,
                                     const TrackingCondition& condition, double time_limit) {
  const auto started = std::chrono::steady_clock::now();
  const Scenario s = tracking_case_scenario(base, path_case, condition, time_limit);
  solvers::Plant plant = make_plant(s);
  ClosedLoop loop = make_closed_loop(s, plant);
  const mpc::ReferencePath& path = loop.tracker->path();
  mpc::TrackingMonitor monitor(path, s.mpc.corridor, s.mpc.progress_window, s.mpc.progress_backtrack);

  TrackingCaseResult r;
  r.name = path_case.name;
  r.path_class = path_case.path_class;
  r.condition = condition.name;
  r.start_offset = std::abs(path.project(path_case.start).n);
  mpc::SimulationOptions o;
  o.duration = time_limit;
  o.droplet_bounds = s.domain;
  o.droplet_mesh = s.mesh;
  o.observe = [&monitor](const solvers::Plant& p) { monitor.update(p.state().time, p.state().droplet.position); };
  o.finished = [&monitor](const solvers::Plant&) { return monitor.reached_end(); };
  const mpc::SimulationSummary sum = mpc::simulate(plant, *loop.controller, o);

  const mpc::TrackingStatus& st = monitor.status();
  r.reached_end = monitor.reached_end();
  r.left_dish = sum.termination == mpc::SimulationSummary::Termination::kLeftDomain ||
                sum.termination == mpc::SimulationSummary::Termination::kNonFinite;
  r.lost = st.lost;
  r.max_abs_n = st.max_abs_n;
  r.approached = st.approached;
  r.approach_s = st.approach_s;
  r.time = sum.final_time;
  r.mean_speed = sum.final_time > 0.0 ? std::max(0.0, monitor.progress()) / sum.final_time : 0.0;
  const auto& solves = loop.tracker->solves();
  r.solves = int(solves.size());
  std::vector<double> wall;
  int fitted = 0, cut = 0;
  for (const auto& v : solves) {
    wall.push_back(v.wall_time);
    fitted += v.fitted ? 1 : 0;
    cut += v.deadline_hit ? 1 : 0;
  }
  if (!wall.empty()) {
    std::sort(wall.begin(), wall.end());
    r.median_solve = wall[wall.size() / 2];
    r.max_solve = wall.back();
    r.fitted_fraction = double(fitted) / double(wall.size());
    r.deadline_fraction = double(cut) / double(wall.size());
  }
  if (!solves.empty()) r.threads = solves.back().threads;
  r.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return r;
}

}  // namespace marangoni::io

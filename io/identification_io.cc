#include "marangoni/io/identification_io.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "marangoni/io/csv.h"

namespace marangoni::io {

namespace id = identification;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string num(double v) { return fmt::format("{:.10g}", v); }

}  // namespace

id::Experiment to_experiment(const TrackedData& f, double max_power) {
  id::Experiment e;
  e.time = f.time;
  e.laser = f.laser_position;
  e.droplet = f.droplet_position;
  e.power.resize(f.size());
  for (std::size_t i = 0; i < f.size(); ++i)
    e.power[i] = f.laser_power_in_watts ? f.laser_power[i] : (f.laser_power[i] > 0.0 ? max_power : 0.0);
  return e;
}

id::ModelSetup identification_setup(const Scenario& s, const id::Experiment& e) {
  id::ModelSetup m;
  m.liquid = s.liquid;
  m.droplet_mass = s.droplet.mass;
  m.drag_law = s.droplet.drag_law;
  m.integrator = s.integrator;
  m.point_source = s.point_source;
  double interval = 0.0;
  for (std::size_t i = 0; i + 1 < e.size(); ++i) interval = std::max(interval, e.time[i + 1] - e.time[i]);
  m.substeps = std::max(1, int(std::ceil(interval / s.step - 1e-9)));
  if (s.thermal_model != ThermalModelType::kPulseSum || s.quadrature != solvers::PulseQuadrature::kLeft ||
      s.compression_tolerance > 0.0) {
    // Any of the scenario's models, rebuilt for each candidate beam.
    const Scenario base = s;
    m.thermal = [base](const solvers::LaserBeam& beam) {
      Scenario c = base;
      c.beam = beam;
      return make_thermal_model(c);
    };
  }
  return m;
}

id::ParameterVector identification_guess(const Scenario& s, const id::Experiment& e, double bias,
                                         int velocity_frames) {
  id::ParameterVector p{};
  p[id::kGain] = s.droplet.thermal_gain * s.liquid.absorption;
  p[id::kDrag] = s.droplet.drag;
  p[id::kRadius] = s.point_source ? 0.0 : s.beam.radius;
  p[id::kBias] = bias;
  // z_0^v: the slope of a least-squares line through the first frames.
  std::vector<double> t, x, y;
  for (std::size_t i = 0; i < e.size() && int(t.size()) < std::max(2, velocity_frames); ++i) {
    if (!std::isfinite(e.droplet[i].x())) continue;
    t.push_back(e.time[i]);
    x.push_back(e.droplet[i].x());
    y.push_back(e.droplet[i].y());
  }
  double tm = 0.0, xm = 0.0, ym = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    tm += t[i];
    xm += x[i];
    ym += y[i];
  }
  const double n = double(std::max<std::size_t>(1, t.size()));
  tm /= n;
  xm /= n;
  ym /= n;
  double stt = 0.0, stx = 0.0, sty = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    stt += (t[i] - tm) * (t[i] - tm);
    stx += (t[i] - tm) * (x[i] - xm);
    sty += (t[i] - tm) * (y[i] - ym);
  }
  p[id::kVelocityX] = stt > 0.0 ? stx / stt : 0.0;
  p[id::kVelocityY] = stt > 0.0 ? sty / stt : 0.0;
  p[id::kPositionX] = e.size() > 0 ? e.droplet[0].x() : 0.0;
  p[id::kPositionY] = e.size() > 0 ? e.droplet[0].y() : 0.0;
  return p;
}

std::string identified_toml(const Scenario& s, const id::IdentificationSummary& r, const std::string& data) {
  const id::ParameterVector& p = r.estimate;
  std::ostringstream o;
  auto interval = [&](int k) {
    if (r.standard_error[k] <= 0.0) return std::string("fixed");
    return fmt::format("{} +- {} (95 %: [{}, {}])", num(p[k]), num(r.standard_error[k]), num(r.lower_interval[k]),
                       num(r.upper_interval[k]));
  };
  o << "# marangoni identify: parameters identified on " << data << " (seed §3.2)\n";
  o << fmt::format("# J_ID = {} m^2 (3.3), residual noise {} mm, {} residuals, status {}\n", num(r.cost),
                   num(1e3 * r.noise), r.residuals, id::to_string(r.status));
  for (int k = 0; k < id::kParameterCount; ++k)
    o << fmt::format("#   {:<10} [{}] {}\n", id::parameter_name(k), id::parameter_unit(k), interval(k));
  o << "# Only beta b_D is identified (§3.2); b_D below is it divided by this beta.\n";
  o << "[liquid]\n";
  o << "absorption = " << num(s.liquid.absorption) << "  # beta, 1/m (as in the scenario)\n";
  o << "\n[droplet]\n";
  o << "thermal_gain = " << num(p[id::kGain] / s.liquid.absorption) << "  # b_D = (beta b_D) / beta, N m/K\n";
  o << "drag = " << num(p[id::kDrag]) << (s.droplet.drag_law == solvers::DragLaw::kQuadratic
                                             ? "  # c_D, kg/m (quadratic drag)\n"
                                             : "  # c_D, kg/s (linear drag)\n");
  // The point mass's start (3.5): the tracked droplet moved delta towards the laser.
  const Vec2 tracked(p[id::kPositionX], p[id::kPositionY]);
  const Vec2 start = r.prediction.point_mass.empty() ? tracked : r.prediction.point_mass.front();
  o << fmt::format("position = [{}, {}]  # m: the point mass at the first frame (bias delta = {} m, 3.5)\n",
                   num(start.x()), num(start.y()), num(p[id::kBias]));
  o << fmt::format("velocity = [{}, {}]  # z0^v, m/s\n", num(p[id::kVelocityX]), num(p[id::kVelocityY]));
  if (!s.point_source) {
    o << "\n[laser]\n";
    o << "radius = " << num(p[id::kRadius]) << "  # r_L, m\n";
  }
  return o.str();
}

bool read_identified(const std::string& path, IdentifiedValues* v, std::string* error) {
  std::string content, why;
  if (!read_input_file(path, 1 << 20, &content, &why)) {
    *error = path + ": the parameter file " + why;
    return false;
  }
  toml::table doc;
  try {
    doc = toml::parse(content, path);
  } catch (const toml::parse_error& e) {
    *error = fmt::format("{}:{}: {}", path, e.source().begin.line, e.description());
    return false;
  }
  auto get = [&](const char* table, const char* key, bool required, double* out) {
    const toml::node* node = doc.at_path(std::string(table) + "." + key).node();
    if (node == nullptr) {
      if (!required) return true;
      *error = fmt::format("{}: {}.{}: missing (the file must have [{}] {} from `marangoni identify`)", path, table,
                           key, table, key);
      return false;
    }
    const std::optional<double> d = node->value<double>();
    if (!d || !std::isfinite(*d)) {
      *error = fmt::format("{}:{}: {}.{}: must be a finite number", path, node->source().begin.line, table, key);
      return false;
    }
    *out = *d;
    return true;
  };
  IdentifiedValues r;
  if (!get("liquid", "absorption", true, &r.absorption) || !get("droplet", "thermal_gain", true, &r.thermal_gain) ||
      !get("droplet", "drag", true, &r.drag) || !get("laser", "radius", false, &r.radius))
    return false;
  if (!(r.absorption > 0.0) || !(r.drag > 0.0) || r.thermal_gain == 0.0 || r.radius < 0.0) {
    *error = path + ": liquid.absorption and droplet.drag must be > 0, droplet.thermal_gain non-zero, "
                    "laser.radius > 0 (absent for the point source)";
    return false;
  }
  *v = r;
  return true;
}

void identification_series(const id::Experiment& e, const id::Prediction& p, Archive* a) {
  for (std::size_t i = 0; i < e.size(); ++i) {
    solvers::PlantState s;
    s.time = e.time[i];
    s.gantry.position = e.laser[i];
    s.laser_target = e.laser[i];
    s.laser_power = e.power[i];
    s.droplet.position = i < p.point_mass.size() && p.finite ? p.point_mass[i] : e.droplet[0];
    a->series.append(s);
  }
}

void add_identification(const id::Experiment& e, const id::IdentificationSummary& r, Archive* a,
                        const std::string& g) {
  const std::size_t n = e.size();
  auto& ds = a->datasets;
  std::vector<double> laser, measured, predicted, point_mass, distance, measured_distance, residual;
  for (std::size_t i = 0; i < n; ++i) {
    const bool seen = std::isfinite(e.droplet[i].x());
    laser.insert(laser.end(), {e.laser[i].x(), e.laser[i].y()});
    measured.insert(measured.end(), {e.droplet[i].x(), e.droplet[i].y()});
    const bool ok = r.prediction.finite && i < r.prediction.droplet.size();
    predicted.insert(predicted.end(), {ok ? r.prediction.droplet[i].x() : kNaN, ok ? r.prediction.droplet[i].y() : kNaN});
    point_mass.insert(point_mass.end(),
                      {ok ? r.prediction.point_mass[i].x() : kNaN, ok ? r.prediction.point_mass[i].y() : kNaN});
    distance.push_back(ok ? r.prediction.distance[i] : kNaN);
    measured_distance.push_back(seen ? (e.droplet[i] - e.laser[i]).norm() : kNaN);
  }
  ds[g + "/t"] = {{n}, e.time, "s"};
  ds[g + "/laser"] = {{n, 2}, laser, "m"};
  ds[g + "/power"] = {{n}, e.power, "W"};
  ds[g + "/measured"] = {{n, 2}, measured, "m"};
  ds[g + "/predicted"] = {{n, 2}, predicted, "m"};
  ds[g + "/point_mass"] = {{n, 2}, point_mass, "m"};
  ds[g + "/distance"] = {{n}, distance, "m"};
  ds[g + "/measured_distance"] = {{n}, measured_distance, "m"};
  ds[g + "/residual"] = {{r.residual.size()}, r.residual, "m"};
  const std::size_t k = std::size_t(id::kParameterCount);
  std::vector<double> est(r.estimate.begin(), r.estimate.end()), se(r.standard_error.begin(), r.standard_error.end()),
      lo(r.lower_interval.begin(), r.lower_interval.end()), hi(r.upper_interval.begin(), r.upper_interval.end()),
      freeflag(k, 0.0);
  for (int j : r.free_parameters) freeflag[std::size_t(j)] = 1.0;
  ds[g + "/estimate"] = {{k}, est, "gain N/K, drag kg/m or kg/s, radius m, bias m, velocity m/s, position m"};
  ds[g + "/standard_error"] = {{k}, se, "as estimate"};
  ds[g + "/lower"] = {{k}, lo, "as estimate"};
  ds[g + "/upper"] = {{k}, hi, "as estimate"};
  ds[g + "/free"] = {{k}, freeflag, "1"};
  const std::size_t nf = r.free_parameters.size();
  if (r.covariance.rows() == long(nf) && nf > 0) {
    std::vector<double> cov(nf * nf), cor(nf * nf);
    for (std::size_t i = 0; i < nf; ++i)
      for (std::size_t j = 0; j < nf; ++j) {
        cov[i * nf + j] = r.covariance(long(i), long(j));
        cor[i * nf + j] = r.correlation(long(i), long(j));
      }
    ds[g + "/covariance"] = {{nf, nf}, cov, "SI products"};
    ds[g + "/correlation"] = {{nf, nf}, cor, "1"};
  }
  if (r.singular_values.size() > 0) {
    ds[g + "/singular_values"] = {{std::size_t(r.singular_values.size())},
                                  std::vector<double>(r.singular_values.data(),
                                                      r.singular_values.data() + r.singular_values.size()),
                                  "m per scaled unit"};
  }
  std::vector<double> idx;
  for (int j : r.free_parameters) idx.push_back(double(j));
  ds[g + "/free_index"] = {{idx.size()}, idx, "1"};
  std::string prefix = g;
  for (char& c : prefix)
    if (c == '/') c = '_';
  auto& sm = a->summary;
  sm[prefix + "_cost"] = r.cost;
  sm[prefix + "_initial_cost"] = r.initial_cost;
  sm[prefix + "_noise"] = r.noise;
  sm[prefix + "_condition"] = std::isfinite(r.condition) ? r.condition : -1.0;
  sm[prefix + "_global_simulations"] = double(r.global.simulations);
  sm[prefix + "_global_seconds"] = r.global.seconds;
  sm[prefix + "_local_simulations"] = double(r.local.simulations);
  sm[prefix + "_local_seconds"] = r.local.seconds;
  sm[prefix + "_local_iterations"] = double(r.local.iterations);
  sm[prefix + "_converged"] = r.converged() ? 1.0 : 0.0;
}

void add_validation(const id::Experiment& e, const id::ValidationSummary& v, Archive* a) {
  add_identification(e, v.fit, a, "identification/validation");
  auto& ds = a->datasets;
  ds["identification/validation/position_error"] = {{v.position_error.size()}, v.position_error, "m"};
  ds["identification/validation/distance_error"] = {{v.distance_error.size()}, v.distance_error, "m"};
  a->summary["identification_validation_horizon"] = v.horizon;
}

void add_steady_state(const id::SteadyStateSummary& s, Archive* a) {
  auto& ds = a->datasets;
  ds["identification/steady/samples"] = {{s.samples.size()}, s.samples, "kg/m per N/K"};
  ds["identification/steady/map_speed"] = {{s.map_speeds.size()}, s.map_speeds, "m/s"};
  ds["identification/steady/map_distance"] = {{s.map_distances.size()}, s.map_distances, "m"};
  ds["identification/steady/map_ratio"] = {{s.map_distances.size(), s.map_speeds.size()}, s.map_ratio,
                                           "kg/m per N/K"};
  auto& sm = a->summary;
  sm["steady_speed"] = s.speed;
  sm["steady_droplet_speed"] = s.droplet_speed;
  sm["steady_distance"] = s.distance;
  sm["steady_ratio"] = s.ratio;
  sm["steady_median"] = s.median;
  sm["steady_lower"] = s.lower;
  sm["steady_upper"] = s.upper;
  sm["steady_linear_sigma"] = s.linear_sigma;
  sm["steady_skewness"] = s.skewness;
  sm["steady_noise"] = s.noise;
}

}  // namespace marangoni::io

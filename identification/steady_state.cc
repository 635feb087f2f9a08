#include "marangoni/identification/steady_state.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <fmt/format.h>

#include "marangoni/kernels/moving_source.h"
#include "marangoni/kernels/portable_random.h"

namespace marangoni::identification {

namespace {

// Least-squares line y = a + b (t - tm) of values against times; residual scatter.
struct LineFit {
  double intercept = 0.0, slope = 0.0, scatter = 0.0;
};
LineFit fit_line(const std::vector<double>& t, const std::vector<double>& y) {
  const double n = double(t.size());
  const double tm = std::accumulate(t.begin(), t.end(), 0.0) / n;
  const double ym = std::accumulate(y.begin(), y.end(), 0.0) / n;
  double stt = 0.0, sty = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    stt += (t[i] - tm) * (t[i] - tm);
    sty += (t[i] - tm) * (y[i] - ym);
  }
  LineFit out;
  out.slope = stt > 0.0 ? sty / stt : 0.0;
  out.intercept = ym;
  double ss = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double r = y[i] - (ym + out.slope * (t[i] - tm));
    ss += r * r;
  }
  out.scatter = t.size() > 2 ? std::sqrt(ss / (n - 2.0)) : 0.0;
  return out;
}

}  // namespace

double steady_gradient(const solvers::LiquidProperties& liquid, double power, double radius, double v,
                       double xi) {
  if (radius > 0.0) {
    // Per unit beta: the kernel with beta = 1.
    kernels::PulseConstants c;
    c.diffusivity = liquid.diffusivity();
    c.heat_capacity = liquid.heat_capacity();
    c.absorption = 1.0;
    c.beam_radius_squared = radius * radius;
    return kernels::moving_gaussian_source_gradient(c, power, v, xi);
  }
  // (3.11) on the axis (|xi| = r), divided by beta.
  const double alpha = liquid.diffusivity();
  const double sigma = v * xi / (2.0 * alpha);
  const double a = std::abs(sigma);
  const double sign = sigma > 0.0 ? 1.0 : (sigma < 0.0 ? -1.0 : 0.0);
  return -(v / (2.0 * alpha)) * (power / (2.0 * M_PI * liquid.conductivity)) * std::exp(-sigma) *
         (std::cyl_bessel_k(1.0, a) * sign + std::cyl_bessel_k(0.0, a));
}

double steady_ratio(const solvers::LiquidProperties& liquid, double power, double radius,
                    solvers::DragLaw drag_law, double v, double xi) {
  const double g = steady_gradient(liquid, power, radius, v, xi);
  // (3.12): b_D w' = c_D |v| v (quadratic) or c_D v (linear); w' = beta g.
  return drag_law == solvers::DragLaw::kQuadratic ? g / (std::abs(v) * v) : g / v;
}

SteadyStateSummary steady_state_identify(const Experiment& e, const solvers::LiquidProperties& liquid,
                                         const SteadyStateOptions& o) {
  SteadyStateSummary out;
  std::vector<double> t, lx, ly, dx, dy;
  double power = 0.0;
  bool off = false;
  for (std::size_t i = 0; i < e.size(); ++i) {
    if (e.time[i] < o.start || e.time[i] > o.end) continue;
    if (e.power[i] <= 0.0) off = true;
    power = std::max(power, e.power[i]);
    if (!std::isfinite(e.droplet[i].x())) continue;
    t.push_back(e.time[i]);
    lx.push_back(e.laser[i].x());
    ly.push_back(e.laser[i].y());
    dx.push_back(e.droplet[i].x());
    dy.push_back(e.droplet[i].y());
  }
  out.frames = t.size();
  if (!(o.end > o.start)) {
    out.message = fmt::format("the steady segment [{}, {}] s is empty", o.start, o.end);
    return out;
  }
  if (t.size() < 5) {
    out.message = fmt::format("the steady segment [{}, {}] s has {} frames with a droplet; at least 5 are needed",
                              o.start, o.end, t.size());
    return out;
  }
  if (off) {
    out.message = "the laser is off during the steady segment: (3.12)-(3.16) need it on throughout";
    return out;
  }
  if (o.power > 0.0) power = o.power;
  const LineFit fx = fit_line(t, lx), fy = fit_line(t, ly);
  const solvers::Vec2 vl(fx.slope, fy.slope);
  out.speed = vl.norm();
  if (!(out.speed > 0.0)) {
    out.message = "the laser does not move during the steady segment: v_ss = 0 has no steady state (3.8)";
    return out;
  }
  const solvers::Vec2 along = vl / out.speed, across(-along.y(), along.x());
  std::vector<double> xi(t.size()), eta(t.size()), s_d(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    const solvers::Vec2 rel(dx[i] - lx[i], dy[i] - ly[i]);
    xi[i] = rel.dot(along);
    eta[i] = rel.dot(across);
    s_d[i] = solvers::Vec2(dx[i], dy[i]).dot(along);
  }
  const LineFit fxi = fit_line(t, xi), feta = fit_line(t, eta), fs = fit_line(t, s_d);
  out.distance = fxi.intercept;
  out.lateral = feta.intercept;
  out.distance_drift = fxi.slope;
  out.droplet_speed = fs.slope;
  // Steady means the droplet keeps pace: its speed is the laser's and the
  // distance does not drift (within 10 % of v_ss over the segment).
  if (std::abs(out.droplet_speed - out.speed) > 0.1 * out.speed ||
      std::abs(out.distance_drift) > 0.1 * out.speed) {
    out.message = fmt::format("the segment is not steady: the droplet moves at {:.4g} mm/s along the laser's motion, "
                              "the laser at {:.4g} mm/s (the distance drifts by {:.4g} mm/s); (3.12)-(3.16) need them "
                              "equal within 10 %", 1e3 * out.droplet_speed, 1e3 * out.speed, 1e3 * out.distance_drift);
    return out;
  }
  if (!(out.distance - o.bias > 0.0)) {
    out.message = fmt::format("the droplet is not ahead of the laser (xi_ss - delta = {:.3g} mm): "
                              "a pushed droplet leads the spot", 1e3 * (out.distance - o.bias));
    return out;
  }
  // The noise: given, or the scatter of the distance about its line (it
  // includes the droplet's deviation from steady state).
  out.noise = o.noise > 0.0 ? o.noise : std::max(fxi.scatter, feta.scatter);
  auto ratio_at = [&](double v, double distance) {
    return steady_ratio(liquid, power, o.radius, o.drag_law, v, distance - o.bias);
  };
  out.ratio = ratio_at(out.speed, out.distance);
  const double hv = 1e-4 * out.speed, hx = 1e-4 * (out.distance - o.bias);
  const double rvp = ratio_at(out.speed + hv, out.distance), rvm = ratio_at(out.speed - hv, out.distance);
  const double rxp = ratio_at(out.speed, out.distance + hx), rxm = ratio_at(out.speed, out.distance - hx);
  out.elasticity_speed = (std::log(std::abs(rvp)) - std::log(std::abs(rvm))) / (2.0 * hv / out.speed);
  out.elasticity_distance =
      (std::log(std::abs(rxp)) - std::log(std::abs(rxm))) / (2.0 * hx / (out.distance - o.bias));

  // Monte Carlo: the tracked droplet of each frame re-drawn about the fitted
  // lines with N(0, noise^2) per axis; the laser is taken as known. (The
  // laser's line fit is redone only through the droplet's speed check.)
  kernels::PortableRandom rng(o.seed);
  out.samples.reserve(std::size_t(std::max(0, o.replicates)));
  std::vector<double> xi_r(t.size());
  const double tm = std::accumulate(t.begin(), t.end(), 0.0) / double(t.size());
  for (int r = 0; r < o.replicates; ++r) {
    for (std::size_t i = 0; i < t.size(); ++i) {
      const double along_noise = out.noise * rng.normal();
      (void)rng.normal();  // the across-motion draw: it does not enter xi
      xi_r[i] = fxi.intercept + fxi.slope * (t[i] - tm) + along_noise;
    }
    const LineFit f = fit_line(t, xi_r);
    out.samples.push_back(ratio_at(out.speed, f.intercept));
  }
  if (!out.samples.empty()) {
    std::vector<double> sorted = out.samples;
    std::sort(sorted.begin(), sorted.end());
    auto quantile = [&sorted](double q) {
      const double pos = q * double(sorted.size() - 1);
      const std::size_t lo = std::size_t(std::floor(pos));
      const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
      return sorted[lo] + (pos - double(lo)) * (sorted[hi] - sorted[lo]);
    };
    out.median = quantile(0.5);
    out.lower = quantile(0.5 * (1.0 - o.confidence));
    out.upper = quantile(0.5 * (1.0 + o.confidence));
    const double mean = std::accumulate(sorted.begin(), sorted.end(), 0.0) / double(sorted.size());
    double m2 = 0.0, m3 = 0.0;
    for (double v : sorted) {
      m2 += (v - mean) * (v - mean);
      m3 += (v - mean) * (v - mean) * (v - mean);
    }
    m2 /= double(sorted.size());
    m3 /= double(sorted.size());
    out.skewness = m2 > 0.0 ? m3 / std::pow(m2, 1.5) : 0.0;
  }
  // Delta method: sigma(xi_ss) = noise / sqrt(frames) for the intercept at the mean time.
  const double sigma_xi = out.noise / std::sqrt(double(t.size()));
  out.linear_sigma = std::abs((rxp - rxm) / (2.0 * hx)) * sigma_xi;

  // Fig. 3.5: the ratio around the measured point.
  const int np = std::max(2, o.map_points);
  for (int i = 0; i < np; ++i) {
    const double f = 1.0 - o.map_span + 2.0 * o.map_span * double(i) / double(np - 1);
    out.map_speeds.push_back(out.speed * f);
    out.map_distances.push_back(o.bias + (out.distance - o.bias) * f);
  }
  for (double d : out.map_distances)
    for (double v : out.map_speeds) out.map_ratio.push_back(ratio_at(v, d));
  out.ok = std::isfinite(out.ratio);
  if (!out.ok) out.message = "the ratio is not finite at the measured point";
  return out;
}

}  // namespace marangoni::identification

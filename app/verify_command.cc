// marangoni verify: Appendix A test T1, the analytic moving point source
// (M1, Lemma 3) against pulse sums (M2, point and Gaussian; 2.44-2.46), with
// Tab. A.1's parameters, and the convergence of M2 to M1 as dt -> 0.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "commands.h"
#include "marangoni/kernels/moving_source.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "progress.h"

namespace marangoni::app {
namespace {

namespace fs = std::filesystem;
using solvers::Vec2;

// Tab. A.1 with the Tab. 3.2 liquid.
struct TabA1 {
  solvers::LiquidProperties liquid{997.0, 4186.0, 0.6, 1e-3, 100.0};
  double speed = 5e-3;    // u, m/s
  double power = 0.5;     // p_L, W
  Vec2 start{5e-3, 0.0};  // m (the 50 x 20 mm FE domain)
  double duration = 8.0;  // s: the spot ends at x = 45 mm, in steady state
};

// M2: the laser swept along the line for the duration, then the model.
solvers::PulseSumModel sweep(const TabA1& a, double beam_radius, double dt,
                             solvers::PulseQuadrature q) {
  solvers::PulseSumOptions o;
  o.quadrature = q;
  solvers::PulseSumModel m(a.liquid, solvers::LaserBeam{beam_radius}, o);
  const long n = std::lround(a.duration / dt);
  const Vec2 v(a.speed, 0.0);
  for (long k = 0; k < n; ++k)
    m.step(dt, a.start + v * (double(k) * dt), a.start + v * (double(k + 1) * dt), a.power, a.power);
  return m;
}

kernels::PulseConstants point_constants(const TabA1& a) {
  return {a.liquid.diffusivity(), a.liquid.heat_capacity(), a.liquid.absorption, 0.0};
}

// Probes in the laser's frame at r >= 0.5 mm, ahead, behind and beside.
const std::vector<Vec2> kProbes = {{-4e-3, 0.5e-3}, {-2e-3, 0.5e-3}, {-1e-3, 0.5e-3},
                                   {0.0, 0.5e-3},   {0.5e-3, 0.5e-3}, {1e-3, 0.5e-3},
                                   {2e-3, 0.0},     {-3e-3, 1.5e-3}};

double max_relative_error(const TabA1& a, const solvers::PulseSumModel& m) {
  const Vec2 source = a.start + Vec2(a.speed * a.duration, 0.0);
  double worst = 0.0;
  for (const Vec2& p : kProbes) {
    const double exact = kernels::moving_point_source(point_constants(a), a.power, a.speed, p.x(), p.y()).temperature;
    worst = std::max(worst, std::abs(m.temperature_at(source + p) - exact) / exact);
  }
  return worst;
}

}  // namespace

int run_verify(const VerifyArgs& args) {
  const fs::path out = args.output_dir;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    fmt::print(stderr, "marangoni verify: --output-dir {}: {}\n", out.string(), ec.message());
    return kExitBadInput;
  }
  const TabA1 a;
  ProgressBar bar("verify T1", !args.quiet);

  // Profiles along the line of motion (Fig. A.1), eta = 0, xi in [-10, 4] mm.
  struct Variant {
    std::string name;
    double radius, dt;
  };
  const std::vector<Variant> variants = {
      {"M2 point dt=10ms", 0.0, 0.010},      {"M2 point dt=40ms", 0.0, 0.040},
      {"M2 point dt=60ms", 0.0, 0.060},      {"M2 gauss rL=0.25mm dt=10ms", 0.25e-3, 0.010},
      {"M2 gauss rL=0.25mm dt=60ms", 0.25e-3, 0.060}, {"M2 gauss rL=1mm dt=10ms", 1e-3, 0.010},
      {"M2 gauss rL=1mm dt=60ms", 1e-3, 0.060}, {"M2 gauss rL=0.25mm dt=40ms", 0.25e-3, 0.040},
      {"M2 gauss rL=1mm dt=40ms", 1e-3, 0.040}};
  const Vec2 source = a.start + Vec2(a.speed * a.duration, 0.0);
  std::vector<double> xi;
  for (int i = 0; i <= 560; ++i) xi.push_back(-10e-3 + 14e-3 * i / 560.0 + 1e-6);  // never on the source
  std::vector<std::vector<double>> columns;
  for (std::size_t v = 0; v < variants.size(); ++v) {
    const auto m = sweep(a, variants[v].radius, variants[v].dt, solvers::PulseQuadrature::kLeft);
    std::vector<double> col;
    for (double x : xi) col.push_back(m.temperature_at(source + Vec2(x, 0.0)));
    columns.push_back(std::move(col));
    bar.update(0.4 * double(v + 1) / double(variants.size()));
  }
  {
    std::ofstream csv(out / "t1_profiles.csv");
    csv << "xi_m,M1_lemma3";
    for (const auto& v : variants) csv << "," << v.name;
    csv << "\n";
    for (std::size_t i = 0; i < xi.size(); ++i) {
      csv << fmt::format("{:.9e},{:.9e}", xi[i],
                         kernels::moving_point_source(point_constants(a), a.power, a.speed, xi[i], 0.0).temperature);
      for (const auto& c : columns) csv << fmt::format(",{:.9e}", c[i]);
      csv << "\n";
    }
  }

  // Convergence of M2 (point) to M1 as dt -> 0, both quadratures.
  const std::vector<double> steps = {0.08, 0.04, 0.02, 0.01, 0.005, 0.0025, 0.00125};
  std::vector<double> left, mid;
  for (std::size_t i = 0; i < steps.size(); ++i) {
    left.push_back(max_relative_error(a, sweep(a, 0.0, steps[i], solvers::PulseQuadrature::kLeft)));
    mid.push_back(max_relative_error(a, sweep(a, 0.0, steps[i], solvers::PulseQuadrature::kMidpoint)));
    bar.update(0.4 + 0.6 * double(i + 1) / double(steps.size()));
  }
  bar.finish();
  auto order = [](const std::vector<double>& e, std::size_t i) {
    return i == 0 ? std::nan("") : std::log2(e[i - 1] / e[i]);
  };
  std::string table =
      "| dt [ms] | M2 point, (2.46) left rule: max rel. error | order | M2 point, midpoint rule: "
      "max rel. error | order |\n|---|---|---|---|---|\n";
  {
    std::ofstream csv(out / "t1_convergence.csv");
    csv << "dt_s,left_max_rel_error,midpoint_max_rel_error\n";
    for (std::size_t i = 0; i < steps.size(); ++i) {
      csv << fmt::format("{:.6e},{:.9e},{:.9e}\n", steps[i], left[i], mid[i]);
      table += fmt::format("| {:g} | {:.3e} | {} | {:.3e} | {} |\n", 1e3 * steps[i], left[i],
                           i ? fmt::format("{:.2f}", order(left, i)) : "–", mid[i],
                           i ? fmt::format("{:.2f}", order(mid, i)) : "–");
    }
  }
  // Away from the source the integrand of (2.42) is smooth and, 40 mm after
  // the start, vanishes with all its derivatives at both ends of the history:
  // by Euler-Maclaurin any uniform rule then converges faster than every
  // power of dt, down to rounding. Check: at Tab. A.1's dt_1 = 10 ms the
  // error is below 1e-5, and it falls monotonically until it reaches 1e-9.
  const std::size_t at10 = 3;
  bool ok = left[at10] < 1e-5 && mid[at10] < 1e-5;
  for (std::size_t i = 1; i < steps.size(); ++i) {
    if (left[i - 1] > 1e-9) ok = ok && left[i] < left[i - 1];
    if (mid[i - 1] > 1e-9) ok = ok && mid[i] < mid[i - 1];
  }
  {
    std::ofstream md(out / "T1.md");
    md << "# Appendix A, test T1: M1 (Lemma 3) against M2 (pulse sums)\n\n"
       << "Tab. A.1: u = 5 mm/s, p_L = 0.5 W, beta = 100 1/m, l_z = 1 mm; liquid Tab. 3.2; the spot\n"
       << "sweeps from x = 5 mm for 8 s. Errors are the largest relative temperature error over\n"
       << "eight probes at 0.5-4 mm from the spot (ahead, behind, beside), M2 with a point source.\n\n"
       << table
       << "\nAway from the source both rules converge faster than any power of dt (the observed\n"
       << "order grows as dt falls) until rounding, ~1e-11: the integrand of (2.42) is smooth and,\n"
       << "40 mm after the start, vanishes with all its derivatives at both ends of the history, so\n"
       << "the Euler-Maclaurin error terms vanish. Where the history has an end that does not vanish\n"
       << "(a laser switched on recently) the left rule (2.46) is first order and the midpoint rule\n"
       << "second order (tests/pulse_sum_model_test.cc). At 60 ms and 80 ms the point pulses are\n"
       << "0.3-0.4 mm apart, comparable to the probes' distance, and the sum is visibly pulsed (Fig. A.1a).\n"
       << "Figures: t1_profiles.png (like Fig. A.1), t1_convergence.png. Data: t1_*.csv.\n"
       << "Written by `marangoni verify`.\n";
  }
  fmt::print("Appendix A T1: M2 (point pulses) -> M1 (Lemma 3) as dt -> 0\n\n{}\n", table);
  fmt::print("error at dt = 10 ms: left rule {:.2e}, midpoint {:.2e}; monotone down to 1e-9: {}\n",
             left[at10], mid[at10], ok ? "ok" : "NOT AS EXPECTED");
  fmt::print("wrote {}/T1.md, t1_profiles.csv, t1_convergence.csv\n", out.string());
  if (!args.no_plots) {
    const int rc = run_python_script("plot_verify.py", {out.string()});
    if (rc != 0) return kExitFailure;
  }
  return ok ? kExitOk : kExitFailure;
}

}  // namespace marangoni::app

// marangoni verify: Appendix A test T1, the analytic moving point source
// (M1, Lemma 3) against pulse sums (M2, point and Gaussian; 2.44-2.46), with
// Tab. A.1's parameters, and the convergence of M2 to M1 as dt -> 0.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "commands.h"
#include "marangoni/kernels/moving_source.h"
#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "marangoni/solvers/spectral_model.h"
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

// A CSV of temperature profiles along the line of motion: xi, M1 (Lemma 3), then the columns.
void write_profiles(const fs::path& path, const TabA1& a, const std::vector<double>& xi,
                    const std::vector<std::string>& names, const std::vector<std::vector<double>>& cols) {
  std::ofstream csv(path);
  csv << "xi_m,M1_lemma3";
  for (const auto& n : names) csv << "," << n;
  csv << "\n";
  for (std::size_t i = 0; i < xi.size(); ++i) {
    csv << fmt::format("{:.9e},{:.9e}", xi[i],
                       kernels::moving_point_source(point_constants(a), a.power, a.speed, xi[i], 0.0).temperature);
    for (const auto& c : cols) csv << fmt::format(",{:.9e}", c[i]);
    csv << "\n";
  }
}

// M3: the FE model (Tab. A.1 mesh, 0.2 mm over 50 x 20 mm) swept like M2.
std::unique_ptr<solvers::FeThermalModel> sweep_fe(const TabA1& a, double beam_radius, double dt) {
  solvers::FeOptions o;
  o.element_size = 0.2e-3;
  std::string error;
  auto m = solvers::FeThermalModel::Create(a.liquid, solvers::LaserBeam{beam_radius},
                                           {{0.0, -10e-3}, {50e-3, 10e-3}}, o, &error);
  const long n = std::lround(a.duration / dt);
  const Vec2 v(a.speed, 0.0);
  for (long k = 0; k < n; ++k)
    m->step(dt, a.start + v * (double(k) * dt), a.start + v * (double(k + 1) * dt), a.power, a.power);
  return m;
}

// T2-T4: M3 against M1 and M2 along the line of motion (Figs A.2-A.3).
std::string fe_tests(const fs::path& out, const TabA1& a, ProgressBar& bar) {
  struct Variant {
    std::string name;
    bool fe;
    double radius, dt;
  };
  const std::vector<Variant> variants = {
      {"M3 gauss rL=0.25mm dt=10ms", true, 0.25e-3, 0.010}, {"M3 gauss rL=0.25mm dt=60ms", true, 0.25e-3, 0.060},
      {"M3 gauss rL=1mm dt=10ms", true, 1e-3, 0.010},       {"M3 gauss rL=1mm dt=60ms", true, 1e-3, 0.060},
      {"M3 point dt=40ms", true, 0.0, 0.040},               {"M2 point dt=40ms", false, 0.0, 0.040},
      {"M3 gauss rL=0.25mm dt=40ms", true, 0.25e-3, 0.040}, {"M2 gauss rL=0.25mm dt=40ms", false, 0.25e-3, 0.040},
      {"M3 gauss rL=1mm dt=40ms", true, 1e-3, 0.040},       {"M2 gauss rL=1mm dt=40ms", false, 1e-3, 0.040}};
  const Vec2 source = a.start + Vec2(a.speed * a.duration, 0.0);
  std::vector<double> xi;
  for (int i = 0; i <= 560; ++i) xi.push_back(-10e-3 + 14e-3 * i / 560.0 + 1e-6);
  std::vector<std::vector<double>> cols;
  for (std::size_t v = 0; v < variants.size(); ++v) {
    std::vector<double> c;
    if (variants[v].fe) {
      const auto m = sweep_fe(a, variants[v].radius, variants[v].dt);
      for (double x : xi) c.push_back(m->temperature_at(source + Vec2(x, 0.0)));
    } else {
      const auto m = sweep(a, variants[v].radius, variants[v].dt, solvers::PulseQuadrature::kLeft);
      for (double x : xi) c.push_back(m.temperature_at(source + Vec2(x, 0.0)));
    }
    cols.push_back(std::move(c));
    bar.update(0.5 + 0.3 * double(v + 1) / double(variants.size()));
  }
  std::vector<std::string> names;
  for (const auto& v : variants) names.push_back(v.name);
  write_profiles(out / "t234_profiles.csv", a, xi, names, cols);
  // The match in the wake, 0.5-10 mm behind the spot: max |M3 - M2| / max M2.
  auto mismatch = [&](std::size_t fe, std::size_t ps, double from) {
    double worst = 0.0, peak = 0.0;
    for (std::size_t i = 0; i < xi.size(); ++i)
      if (xi[i] < from) {
        worst = std::max(worst, std::abs(cols[fe][i] - cols[ps][i]));
        peak = std::max(peak, cols[ps][i]);
      }
    return worst / peak;
  };
  return fmt::format(
      "| source, dt = 40 ms | max abs(M3 - M2) / max M2, 0.5-10 mm behind the spot | 2-10 mm behind |\n"
      "|---|---|---|\n| point | {:.2e} | {:.2e} |\n| Gaussian r_L = 0.25 mm | {:.2e} | {:.2e} |\n"
      "| Gaussian r_L = 1 mm | {:.2e} | {:.2e} |\n",
      mismatch(4, 5, -0.5e-3), mismatch(4, 5, -2e-3), mismatch(6, 7, -0.5e-3), mismatch(6, 7, -2e-3),
      mismatch(8, 9, -0.5e-3), mismatch(8, 9, -2e-3));
}

// FE convergence against the exact Gaussian pulse (Lemma 2, corrected) on a
// 24 mm square: a pulse (r_L = 1 mm) interpolated at t0 = 0.2 s, evolved
// without load to t1 = 1.2 s by the spectral solver (the FE model's discrete
// dynamics). In h: the exponential step (exact in time); in dt: Crank-Nicolson
// against the exponential step on the same 0.1 mm mesh.
std::string convergence(const fs::path& out, ProgressBar& bar, std::vector<double>* space_errors,
                        std::vector<double>* time_errors) {
  const solvers::LiquidProperties liquid{997.0, 4186.0, 0.6, 1e-3, 100.0};
  const kernels::PulseConstants c{liquid.diffusivity(), liquid.heat_capacity(), liquid.absorption, 1e-6};
  const double energy = 0.05, t0 = 0.2, t1 = 1.2;
  const solvers::Box box{{-12e-3, -12e-3}, {12e-3, 12e-3}};
  auto make = [&](double h, solvers::ModalStep step) {
    solvers::SpectralOptions o;
    o.element_size = h;
    o.time_step = step;
    std::string error;
    auto m = solvers::SpectralThermalModel::Create(liquid, solvers::LaserBeam{1e-3}, box, o, &error);
    const auto& mesh = m->mesh();
    std::vector<double> w(mesh.free_count());
    for (std::size_t j = 1; j < mesh.ny(); ++j)
      for (std::size_t i = 1; i < mesh.nx(); ++i) {
        const Vec2 p = mesh.node(i, j);
        w[(j - 1) * (mesh.nx() - 1) + (i - 1)] = kernels::pulse_field(c, energy, t0, p.x(), p.y()).temperature;
      }
    m->set_nodal_state(w);
    return m;
  };
  auto error_vs_exact = [&](const solvers::SpectralThermalModel& m) {
    const auto w = m.nodal_field();
    const auto& mesh = m.mesh();
    double worst = 0.0, peak = 0.0;
    for (std::size_t j = 1; j < mesh.ny(); ++j)
      for (std::size_t i = 1; i < mesh.nx(); ++i) {
        const Vec2 p = mesh.node(i, j);
        const double exact = kernels::pulse_field(c, energy, t1, p.x(), p.y()).temperature;
        worst = std::max(worst, std::abs(w[(j - 1) * (mesh.nx() - 1) + (i - 1)] - exact));
        peak = std::max(peak, exact);
      }
    return worst / peak;
  };
  const std::vector<double> hs = {0.4e-3, 0.2e-3, 0.1e-3, 0.05e-3};
  for (double h : hs) {
    auto m = make(h, solvers::ModalStep::kExponential);
    m->step(t1 - t0, Vec2::Zero(), Vec2::Zero(), 0.0, 0.0);
    space_errors->push_back(error_vs_exact(*m));
  }
  bar.update(0.9);
  const std::vector<double> dts = {0.2, 0.1, 0.05, 0.025};
  auto reference = make(0.1e-3, solvers::ModalStep::kExponential);
  reference->step(t1 - t0, Vec2::Zero(), Vec2::Zero(), 0.0, 0.0);
  const auto ref = reference->nodal_field();
  double ref_peak = 0.0;
  for (double v : ref) ref_peak = std::max(ref_peak, std::abs(v));
  for (double dt : dts) {
    auto m = make(0.1e-3, solvers::ModalStep::kCrankNicolson);
    for (long k = 0; k < std::lround((t1 - t0) / dt); ++k) m->step(dt, Vec2::Zero(), Vec2::Zero(), 0.0, 0.0);
    const auto w = m->nodal_field();
    double worst = 0.0;
    for (std::size_t i = 0; i < w.size(); ++i) worst = std::max(worst, std::abs(w[i] - ref[i]));
    time_errors->push_back(worst / ref_peak);
  }
  bar.update(1.0);
  std::ofstream csv(out / "fe_convergence.csv");
  csv << "h_m,space_max_rel_error,dt_s,time_max_rel_error\n";
  std::string table = "| h [mm] | max rel. error vs Lemma 2 | order | dt [ms] | CN max rel. error vs exact-in-time | order |\n"
                      "|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < hs.size(); ++i) {
    csv << fmt::format("{:.6e},{:.9e},{:.6e},{:.9e}\n", hs[i], (*space_errors)[i], dts[i], (*time_errors)[i]);
    table += fmt::format("| {:g} | {:.3e} | {} | {:g} | {:.3e} | {} |\n", 1e3 * hs[i], (*space_errors)[i],
                         i ? fmt::format("{:.2f}", std::log2((*space_errors)[i - 1] / (*space_errors)[i])) : "–",
                         1e3 * dts[i], (*time_errors)[i],
                         i ? fmt::format("{:.2f}", std::log2((*time_errors)[i - 1] / (*time_errors)[i])) : "–");
  }
  return table;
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
    bar.update(0.1 * double(v + 1) / double(variants.size()));
  }
  {
    std::vector<std::string> names;
    for (const auto& v : variants) names.push_back(v.name);
    write_profiles(out / "t1_profiles.csv", a, xi, names, columns);
  }

  // Convergence of M2 (point) to M1 as dt -> 0, both quadratures.
  const std::vector<double> steps = {0.08, 0.04, 0.02, 0.01, 0.005, 0.0025, 0.00125};
  std::vector<double> left, mid;
  for (std::size_t i = 0; i < steps.size(); ++i) {
    left.push_back(max_relative_error(a, sweep(a, 0.0, steps[i], solvers::PulseQuadrature::kLeft)));
    mid.push_back(max_relative_error(a, sweep(a, 0.0, steps[i], solvers::PulseQuadrature::kMidpoint)));
    bar.update(0.1 + 0.4 * double(i + 1) / double(steps.size()));
  }
  const std::string t234 = fe_tests(out, a, bar);
  std::vector<double> space, time;
  const std::string fe_table = convergence(out, bar, &space, &time);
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
  const double space_order = std::log2(space[space.size() - 2] / space.back());
  const double time_order = std::log2(time[time.size() - 2] / time.back());
  const bool fe_ok = std::abs(space_order - 2.0) < 0.3 && std::abs(time_order - 2.0) < 0.3;
  {
    std::ofstream md(out / "T2-T4.md");
    md << "# Appendix A, tests T2-T4: the FE model (M3) against M1 and M2\n\n"
       << "Tab. A.1 (u = 5 mm/s, p_L = 0.5 W, beta = 100 1/m, l_z = 1 mm), FE domain 50 x 20 mm at\n"
       << "0.2 mm, Dirichlet w = 0, Crank-Nicolson (2.71), the load with l_z (DESIGN.md erratum 2).\n"
       << "Profiles along the line of motion in t234_profiles.csv / t234_profiles.png (like Figs\n"
       << "A.2-A.3). With the load carrying l_z, M3 and M2 match in the wake:\n\n"
       << t234
       << "\nThe differences sit within 2 mm behind the spot, where the field is steep: M2's left rule\n"
       << "(2.46) emits each step's pulse at its start, so its profile lags Crank-Nicolson's by\n"
       << "u dt / 2 = 0.1 mm at 40 ms (with dt = 10 ms and the midpoint rule FE and the pulse sum agree\n"
       << "to 1.95% at this mesh, tests/fe_test.cc). Under a narrow beam (r_L = 0.25 mm, about one\n"
       << "element) and for the point source the FE field at the spot is under-resolved, as Appendix A\n"
       << "suspected; away from it the two models now match (Appendix A's \"do not match\" was erratum 2).\n\n"
       << "## Convergence against the exact Gaussian pulse (Lemma 2, corrected)\n\n"
       << "A pulse (r_L = 1 mm) interpolated at t0 = 0.2 s on a 24 mm square, evolved without load to\n"
       << "t1 = 1.2 s: in h with the exact-in-time exponential step, in dt with Crank-Nicolson against\n"
       << "the exponential step on the same 0.1 mm mesh (the spectral solver is the FE model's\n"
       << "discrete dynamics, tested equal to CHOLMOD to 1e-10).\n\n"
       << fe_table
       << fmt::format("\nObserved orders at the finest pair: {:.2f} in h, {:.2f} in dt (both expected 2).\n",
                      space_order, time_order)
       << "Figures: t234_profiles.png, fe_convergence.png. Written by `marangoni verify`.\n";
  }
  fmt::print("Appendix A T2-T4: M3 (FE) against M2 in the wake\n\n{}\n", t234);
  fmt::print("FE convergence against Lemma 2\n\n{}\n", fe_table);
  fmt::print("observed orders: {:.2f} in h, {:.2f} in dt (expected 2): {}\n", space_order, time_order,
             fe_ok ? "ok" : "NOT AS EXPECTED");
  fmt::print("Appendix A T1: M2 (point pulses) -> M1 (Lemma 3) as dt -> 0\n\n{}\n", table);
  fmt::print("error at dt = 10 ms: left rule {:.2e}, midpoint {:.2e}; monotone down to 1e-9: {}\n",
             left[at10], mid[at10], ok ? "ok" : "NOT AS EXPECTED");
  fmt::print("wrote {0}/T1.md, {0}/T2-T4.md and their CSVs\n", out.string());
  if (!args.no_plots) {
    const int rc = run_python_script("plot_verify.py", {out.string()});
    if (rc != 0) return kExitFailure;
  }
  return ok && fe_ok ? kExitOk : kExitFailure;
}

}  // namespace marangoni::app

// The modal FE model at the mode counts the dish presets use (issue 17): on
// the Gmsh dish graded to <= 0.2 mm along the §4.5 path, the truncated modal
// model against CHOLMOD Crank-Nicolson on the same mesh (the full basis equals
// CHOLMOD to rounding: mesh_test), its truncation error within the computed
// bound, the field and gradient at the droplet, and the forecast's
// interpolated load against the exact one. Minutes of CPU (two Lanczos
// eigensolves on 14k unknowns): not under the sanitizers.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "marangoni/solvers/mesh2d.h"
#include "marangoni/solvers/mesh_fe_model.h"
#include "marangoni/solvers/modal_model.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};
const ms::LaserBeam kBeam{1.02e-3};

std::shared_ptr<const ms::Mesh2D> dish() {
  static std::shared_ptr<const ms::Mesh2D> mesh = [] {
    auto m = std::make_shared<ms::Mesh2D>();
    std::string error;
    EXPECT_TRUE(ms::read_gmsh(MARANGONI_SOURCE_DIR "/scenarios/meshes/dish_sec45.msh", 1e-3, m.get(), &error)) << error;
    return m;
  }();
  return mesh;
}

std::string cache_dir() {
  const char* d = std::getenv("MARANGONI_CACHE");
  return d && *d ? d : "";
}

// The laser along the §4.5 path (shifted into the dish), 1.5 mm behind a
// point that moves at 4 mm/s, switched on for 30 ms of every 90 ms (as the
// direct strategy's pulses).
Vec2 path_point(double s) {
  const Vec2 a(-5e-3, -3.5e-3), b(1e-3, -3.5e-3), c(5.5e-3, 4.3e-3);
  const double l1 = (b - a).norm();
  if (s < l1) return a + (b - a) * (s / l1);
  return b + (c - b).normalized() * (s - l1);
}

}  // namespace

TEST(DishModal, TruncatedModesAgainstCholmodAtThePresetsModeCounts) {
  std::string error;
  auto fe = ms::MeshFeThermalModel::Create(kWater, kBeam, dish(), {}, &error);
  ASSERT_TRUE(fe) << error;
  const ms::MeshSpace space(dish(), ms::WallCondition::kDirichlet);
  Eigen::SparseMatrix<double> mbar, kbar;
  space.matrices(0.0, &mbar, &kbar);
  // MARANGONI_DISH_MODES (a comma list) measures other counts (results/fe.md).
  std::vector<std::size_t> counts = {200, 800};
  if (const char* env = std::getenv("MARANGONI_DISH_MODES"); env && *env) {
    counts.clear();
    for (const char* p = env; *p;) {
      char* end = nullptr;
      counts.push_back(std::size_t(std::strtoul(p, &end, 10)));
      p = *end == ',' ? end + 1 : end;
      if (end == p && *p) break;
    }
  }
  for (std::size_t modes : counts) {
    ms::ModalOptions mo;
    mo.basis.modes = modes;
    mo.basis.cache_dir = cache_dir();
    ms::ModalBasisSummary summary;
    auto modal = ms::ModalThermalModel::Create(kWater, kBeam, dish(), mo, &error, &summary);
    ASSERT_TRUE(modal) << error;
    auto reference = fe->clone();
    const double dt = 0.01, power = 0.003;
    double worst_t = 0.0, worst_g = 0.0, peak_t = 0.0, peak_g = 0.0, worst_ratio = 0.0;
    for (int k = 0; k < 300; ++k) {
      const double t0 = k * dt, t1 = (k + 1) * dt;
      const Vec2 x0 = path_point(4e-3 * t0), x1 = path_point(4e-3 * t1);
      const double p = (k % 9) < 3 ? power : 0.0;
      reference->step(dt, x0, x1, p, p);
      modal->step(dt, x0, x1, p, p);
      if (k % 30 != 29) continue;
      // The truncation error (Mbar-norm of the difference) within the bound.
      const auto& w = static_cast<const ms::MeshFeThermalModel&>(*reference).state();
      const std::vector<double> v = modal->nodal_field();
      Eigen::VectorXd d(Eigen::Index(w.size()));
      for (std::size_t i = 0; i < w.size(); ++i) d[Eigen::Index(i)] = w[i] - v[i];
      const double err = std::sqrt(d.dot(mbar * d));
      EXPECT_LE(err, modal->truncation_bound()) << modes << " modes, step " << k;
      worst_ratio = std::max(worst_ratio, err / modal->truncation_bound());
      // At the droplet, 1.5 mm ahead of the laser: what the MPC predicts with.
      const Vec2 drop = path_point(4e-3 * t1 + 1.5e-3);
      worst_t = std::max(worst_t, std::abs(modal->temperature_at(drop) - reference->temperature_at(drop)));
      worst_g = std::max(worst_g, (modal->gradient_at(drop) - reference->gradient_at(drop)).norm());
      peak_t = std::max(peak_t, std::abs(reference->temperature_at(drop)));
      peak_g = std::max(peak_g, reference->gradient_at(drop).norm());
    }
    std::printf("%zu of %zu modes (%s, %.1f s): at the droplet |dT| %.2e of %.2e K (%.2f%%), |d grad T| %.2e of "
                "%.2e K/m (%.2f%%); |error|_M / bound <= %.3f\n",
                modes, space.free_count(), summary.solver.c_str(), summary.seconds, worst_t, peak_t,
                100 * worst_t / peak_t, worst_g, peak_g, 100 * worst_g / peak_g, worst_ratio);
    // What is asserted is the bound; the error at the droplet is what it is
    // (results/fe.md: the global modes of the whole dish resolve ~5 mm
    // wavelengths at 800 modes, not the 1 mm beam 1.5 mm from the droplet).
    EXPECT_LT(worst_ratio, 1.0);
  }
}

TEST(DishModal, InterpolatedForecastLoadAgainstTheExactLoad) {
  std::string error;
  ms::ModalOptions mo;
  mo.basis.modes = 200;
  mo.basis.cache_dir = cache_dir();
  mo.truncation_estimate = false;
  auto exact = ms::ModalThermalModel::Create(kWater, kBeam, dish(), mo, &error);
  ASSERT_TRUE(exact) << error;
  mo.interpolated_forecast_load = true;
  auto interp = ms::ModalThermalModel::Create(kWater, kBeam, exact->space(), exact->basis_ptr(), mo, &error);
  ASSERT_TRUE(interp) << error;
  // Candidate responses from rest: 0.5 s of 3 mW at lasers around the droplet.
  const Vec2 drop(-2.0e-3, -3.5e-3);
  const ms::Horizon h{0.03, 33, std::vector<double>(17, 0.003)};
  std::vector<Vec2> lasers;
  for (int c = 0; c < 12; ++c) {
    const double a = 6.283185307179586 * c / 12;
    lasers.push_back(drop + 1.5e-3 * Vec2(std::cos(a), std::sin(a)) + Vec2(0.037e-3 * c, -0.021e-3 * c));
  }
  const auto fa = exact->forecast(h), fb = interp->forecast(h);
  auto ba = fa->begin(lasers), bb = fb->begin(lasers);
  std::vector<Vec2> d(lasers.size(), drop), ga(lasers.size()), gb(lasers.size());
  std::vector<double> ta(lasers.size()), tb(lasers.size());
  double worst = 0.0, peak = 0.0;
  for (int k = 1; k <= h.steps; ++k) {
    ba->at_step(k, d, ga, ta);
    bb->at_step(k, d, gb, tb);
    for (std::size_t c = 0; c < lasers.size(); ++c) {
      worst = std::max(worst, (ga[c] - gb[c]).norm());
      peak = std::max(peak, ga[c].norm());
    }
  }
  std::printf("interpolated against exact candidate loads: gradient at the droplet within %.3f%% of its peak\n",
              100 * worst / peak);
  EXPECT_LT(worst / peak, 0.01);
}

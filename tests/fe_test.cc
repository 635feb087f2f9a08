// The finite-element thermal model (seed §2.3.2): matrices, loads, energy,
// probes, CHOLMOD multi-RHS stepping, the forecast, and agreement with the
// pulse sum far from the boundary.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};

ms::RectMesh mesh(double size, ms::Box box = {{0, 0}, {16e-3, 12e-3}}) {
  ms::RectMesh m;
  std::string error;
  EXPECT_TRUE(ms::RectMesh::Create(box, size, &m, &error)) << error;
  return m;
}

double max_abs_difference(const Eigen::SparseMatrix<double>& a, const Eigen::SparseMatrix<double>& b) {
  return Eigen::MatrixXd(a - b).cwiseAbs().maxCoeff();
}

TEST(FeMesh, KroneckerMatricesEqualElementAssemblyAndAreSymmetric) {
  const auto m = mesh(1e-3);  // Tab. 4.5's domain at 1 mm: 16 x 12 elements
  Eigen::SparseMatrix<double> me, ke;
  m.assemble_by_elements(&me, &ke);
  EXPECT_LT(max_abs_difference(m.mass(), me), 1e-20);
  EXPECT_LT(max_abs_difference(m.stiffness(), ke), 1e-12);
  EXPECT_LT(max_abs_difference(m.mass(), Eigen::SparseMatrix<double>(m.mass().transpose())), 1e-22);
  EXPECT_LT(max_abs_difference(m.stiffness(), Eigen::SparseMatrix<double>(m.stiffness().transpose())), 1e-14);
}

TEST(FeMesh, MassSumsToTheAreaAndStiffnessAnnihilatesConstants) {
  const auto m = mesh(0.3e-3);
  Eigen::SparseMatrix<double> mf, kf;
  m.assemble_by_elements(&mf, &kf, /*all_nodes=*/true);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(mf.rows());
  // sum of M = area l_z rho c_p once the physical factors are applied (2.62).
  EXPECT_NEAR(ones.dot(mf * ones), 16e-3 * 12e-3, 1e-17);
  EXPECT_NEAR(kWater.thickness * kWater.heat_capacity() * ones.dot(mf * ones),
              16e-3 * 12e-3 * kWater.thickness * kWater.heat_capacity(), 1e-9);
  EXPECT_LT((kf * ones).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(FeMesh, ProbesAreExactOnABilinearField) {
  const auto m = mesh(0.5e-3);
  auto f = [](const Vec2& p) { return 1.0 + 200.0 * p.x() - 300.0 * p.y() + 4e4 * p.x() * p.y(); };
  std::vector<double> w(m.free_count());
  for (std::size_t j = 1; j < m.ny(); ++j)
    for (std::size_t i = 1; i < m.nx(); ++i) w[(j - 1) * (m.nx() - 1) + (i - 1)] = f(m.node(i, j));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(1e-3, 15e-3), uy(1e-3, 11e-3);  // away from the boundary elements
  for (int n = 0; n < 200; ++n) {
    const Vec2 p(ux(rng), uy(rng));
    EXPECT_NEAR(m.value_at(w, p), f(p), 1e-12);
    const Vec2 g = m.gradient_at(w, p);
    EXPECT_NEAR(g.x(), 200.0 + 4e4 * p.y(), 1e-8);
    EXPECT_NEAR(g.y(), -300.0 + 4e4 * p.x(), 1e-8);
  }
}

TEST(FeMesh, LoadsCarryThePower) {
  const auto m = mesh(0.1e-3);
  const Vec2 centre(8e-3, 6e-3);
  double point = 0, quad = 0, part = 0;
  for (const auto& [i, v] : m.point_load(centre + Vec2(0.037e-3, 0.011e-3))) point += v;
  for (const auto& [i, v] : m.gaussian_load_quadrature(centre, 0.5e-3)) quad += v;
  for (const auto& [i, v] : m.gaussian_load_partition(centre, 0.5e-3)) part += v;
  EXPECT_NEAR(point, 1.0, 1e-15);  // partition of unity (2.64)
  EXPECT_NEAR(quad, 1.0, 1e-9);    // the Gaussian integrates to one watt (2.65)
  EXPECT_NEAR(part, 1.0, 1e-15);   // (2.67) by construction
}

std::unique_ptr<ms::FeThermalModel> model(double size, double radius, ms::FeLoadRule rule,
                                          ms::Box box = {{0, 0}, {16e-3, 12e-3}}) {
  ms::FeOptions o;
  o.element_size = size;
  o.load = rule;
  std::string error;
  auto m = ms::FeThermalModel::Create(kWater, ms::LaserBeam{radius}, box, o, &error);
  EXPECT_TRUE(m) << error;
  return m;
}

// l_z rho c_p integral(w dA) equals the absorbed energy beta l_z sum(p dt)
// until heat reaches the boundary (erratum 2: the load carries l_z).
TEST(FeModel, HeatContentIsTheAbsorbedEnergy) {
  for (auto rule : {ms::FeLoadRule::kPartition, ms::FeLoadRule::kQuadrature}) {
    auto m = model(0.2e-3, 0.5e-3, rule);
    double absorbed = 0.0;
    Vec2 x(7e-3, 6e-3);
    for (int k = 0; k < 100; ++k) {
      const Vec2 next = x + Vec2(1e-5, 0.0);
      m->step(0.01, x, next, 0.42, 0.42);
      absorbed += kWater.absorption * kWater.thickness * 0.42 * 0.01;
      x = next;
    }
    EXPECT_NEAR(m->heat_content() / absorbed, 1.0, rule == ms::FeLoadRule::kPartition ? 1e-9 : 1e-6);
  }
}

TEST(FeModel, MultiColumnStepEqualsSingleColumnSteps) {
  auto m = model(0.3e-3, 1e-3, ms::FeLoadRule::kQuadrature);
  const std::size_t n = m->state().size();
  const int k = 5;
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> states(n * k), loads(n * k);
  for (auto& v : states) v = u(rng);
  for (auto& v : loads) v = 1e-6 * u(rng);
  std::vector<double> together = states;
  m->step_columns(0.03, together, loads, k);
  for (int c = 0; c < k; ++c) {
    std::vector<double> one(states.begin() + c * long(n), states.begin() + (c + 1) * long(n));
    m->step_columns(0.03, one, std::span(loads).subspan(std::size_t(c) * n, n), 1);
    for (std::size_t i = 0; i < n; ++i) EXPECT_NEAR(together[std::size_t(c) * n + i], one[i], 1e-13);
  }
}

TEST(FeModel, ForecastBatchEqualsSteppingCopiedModels) {
  auto m = model(0.3e-3, 1e-3, ms::FeLoadRule::kQuadrature);
  for (int k = 0; k < 20; ++k) m->step(0.01, Vec2(4e-3, 6e-3), Vec2(4e-3, 6e-3), 0.42, 0.42);
  ms::Horizon h{0.03, 10, {0.42, 0.42, 0.42}};
  const std::vector<Vec2> laser{Vec2(6e-3, 6e-3), Vec2(5e-3, 7e-3)};
  const std::vector<Vec2> droplet{Vec2(8e-3, 6.5e-3), Vec2(7e-3, 8e-3)};
  auto forecast = m->forecast(h);
  auto batch = forecast->begin(laser);
  std::vector<std::unique_ptr<ms::ThermalModel>> copies;
  for (std::size_t c = 0; c < laser.size(); ++c) copies.push_back(m->clone());
  std::vector<Vec2> g(2);
  std::vector<double> w(2);
  for (int k = 1; k <= h.steps; ++k) {
    const double p = k - 1 < 3 ? 0.42 : 0.0;
    for (std::size_t c = 0; c < laser.size(); ++c) copies[c]->step(h.step, laser[c], laser[c], p, p);
    batch->at_step(k, droplet, g, w);
    for (std::size_t c = 0; c < laser.size(); ++c) {
      // The copy ramps the power down over step 3 -> 4 (trapezoidal load); the
      // forecast's schedule is piecewise constant. Compare where they agree.
      if (k <= 3) {
        EXPECT_LT((g[c] - copies[c]->gradient_at(droplet[c])).norm(), 1e-10 * g[c].norm()) << k;
        EXPECT_NEAR(w[c], copies[c]->temperature_at(droplet[c]), 1e-10 * w[c]);
      }
    }
  }
}

// Far from the boundary FE and the pulse sum solve the same problem: App. A's
// line (Tab. A.1, u = 5 mm/s, r_L = 1 mm) on the 50 x 20 mm domain. Probes in
// the wake, where the field matters (ahead of the spot it is 1e-4 of the peak).
struct Agreement {
  double temperature, gradient_recovered, gradient_element;
};
Agreement agreement(double h) {
  const ms::LiquidProperties a1{997.0, 4186.0, 0.6, 1e-3, 100.0};
  ms::FeOptions o;
  o.element_size = h;
  std::string error;
  auto fe = ms::FeThermalModel::Create(a1, ms::LaserBeam{1e-3}, {{0, -10e-3}, {50e-3, 10e-3}}, o, &error);
  EXPECT_TRUE(fe) << error;
  ms::PulseSumOptions po;
  po.quadrature = ms::PulseQuadrature::kMidpoint;
  ms::PulseSumModel ps(a1, ms::LaserBeam{1e-3}, po);
  const double dt = 0.01;
  Vec2 x(5e-3, 0.0);
  for (int k = 0; k < 300; ++k) {
    const Vec2 next = x + Vec2(5e-3 * dt, 0.0);
    fe->step(dt, x, next, 0.5, 0.5);
    ps.step(dt, x, next, 0.5, 0.5);
    x = next;
  }
  Agreement worst{0, 0, 0};
  for (const Vec2& d : {Vec2(-2e-3, 1.03e-3), Vec2(-5e-3, 0.47e-3), Vec2(-3e-3, -0.71e-3),
                        Vec2(-6e-3, 0.53e-3), Vec2(-1.5e-3, 1.51e-3), Vec2(-0.5e-3, 0.77e-3)}) {
    const Vec2 p = x + d;
    const Vec2 g = ps.gradient_at(p);
    worst.temperature = std::max(worst.temperature, std::abs(fe->temperature_at(p) / ps.temperature_at(p) - 1));
    worst.gradient_recovered = std::max(worst.gradient_recovered, (fe->mesh().recovered_gradient_at(fe->state(), p) - g).norm() / g.norm());
    worst.gradient_element = std::max(worst.gradient_element, (fe->mesh().gradient_at(fe->state(), p) - g).norm() / g.norm());
  }
  return worst;
}

TEST(FeModel, AgreesWithThePulseSumFarFromTheBoundary) {
  const Agreement coarse = agreement(0.2e-3), fine = agreement(0.1e-3);
  std::printf("h = 0.2 mm: temperature %.2e, recovered gradient %.2e, (2.60) gradient %.2e\n",
              coarse.temperature, coarse.gradient_recovered, coarse.gradient_element);
  std::printf("h = 0.1 mm: temperature %.2e, recovered gradient %.2e, (2.60) gradient %.2e\n",
              fine.temperature, fine.gradient_recovered, fine.gradient_element);
  EXPECT_LT(coarse.temperature, 0.02);  // Tab. A.1's own mesh, 0.2 mm, is converged for w
  EXPECT_LT(fine.temperature, 0.01);
  EXPECT_LT(fine.gradient_recovered, 0.02);
  // The recovered gradient is second order (halving h about quarters it);
  // (2.60)'s piecewise-constant gradient stays at ~10% on these probes: its
  // O(h) error depends on where in its element a probe falls.
  EXPECT_GT(coarse.gradient_recovered / fine.gradient_recovered, 2.8);
  EXPECT_GT(fine.gradient_element, 5 * fine.gradient_recovered);
}

TEST(FeModel, BadMeshesAreRefusedOrWarned) {
  std::string error;
  ms::FeOptions o;
  o.element_size = 10e-3;  // larger than half of 16 x 12 mm
  EXPECT_FALSE(ms::FeThermalModel::Create(kWater, ms::LaserBeam{1e-3}, {{0, 0}, {16e-3, 12e-3}}, o, &error));
  EXPECT_NE(error.find("larger than half the domain"), std::string::npos);
  o.element_size = -1.0;
  EXPECT_FALSE(ms::FeThermalModel::Create(kWater, ms::LaserBeam{1e-3}, {{0, 0}, {16e-3, 12e-3}}, o, &error));
  o.element_size = 0.5e-3;  // coarser than r_L = 0.25 mm: built, with a warning
  auto m = ms::FeThermalModel::Create(kWater, ms::LaserBeam{0.25e-3}, {{0, 0}, {16e-3, 12e-3}}, o, &error);
  ASSERT_TRUE(m);
  EXPECT_NE(m->summary().warning.find("beam radius"), std::string::npos);
  // A laser outside the mesh deposits nothing.
  EXPECT_TRUE(m->load_at(Vec2(0.1, 0.1)).empty());
}

}  // namespace

namespace {
// The stencil multiply equals the assembled sparse matrices'.
TEST(FeMesh, StencilEqualsTheAssembledMatrices) {
  ms::RectMesh m;
  std::string error;
  ASSERT_TRUE(ms::RectMesh::Create({{0, 0}, {5e-3, 3e-3}}, 0.25e-3, &m, &error));
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::VectorXd w(Eigen::Index(m.free_count()));
  for (auto& v : w) v = u(rng);
  const double a = 5.8e6, b = -0.0042;
  const Eigen::VectorXd ref = (a * m.mass() + b * m.stiffness()) * w;
  std::vector<double> out(m.free_count());
  m.apply(a, b, {w.data(), m.free_count()}, out);
  for (std::size_t i = 0; i < out.size(); ++i) EXPECT_NEAR(out[i], ref[Eigen::Index(i)], 1e-12 * ref.cwiseAbs().maxCoeff());
}
}  // namespace

// FE on any 2-D domain (issue 17): the unstructured mesh and its Gmsh reader,
// the FE model on it against the heat equation's Bessel series on a disc
// (Dirichlet and Robin walls: convergence orders in h and dt), against the
// rectangle's FE model and DST spectral solver, the exact modal reduction
// (all modes = CHOLMOD CN; truncation within its bound; Spectra = dense).
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <unistd.h>

#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/mesh2d.h"
#include "marangoni/solvers/mesh_fe_model.h"
#include "marangoni/solvers/modal_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};
const std::string kData = MARANGONI_SOURCE_DIR "/tests/data/meshes/";

std::shared_ptr<const ms::Mesh2D> disc(double radius, double h) {
  auto m = std::make_shared<ms::Mesh2D>();
  std::string error;
  EXPECT_TRUE(ms::Mesh2D::Disc(Vec2::Zero(), radius, h, radius, h, m.get(), &error)) << error;
  return m;
}

// ---- The heat equation on a disc: Bessel series (independent of the FE code).
// dw/dt = alpha lap w + q psi(r), psi = 2/(pi r_L^2) exp(-2 r^2/r_L^2), q = beta P/(rho c_p),
// from rest; wall Dirichlet (Bi = 0 means w = 0) or Robin -k w_r = h w (Bi = h R / k).
// Eigenfunctions J0(mu_n r), mu_n R the roots of  Bi J0(x) - x J1(x) = 0  (Robin)
// or J0(x) = 0 (Dirichlet).
struct BesselDisc {
  double radius = 0.0, beam = 0.0, q = 0.0, alpha = 0.0;
  bool robin = false;
  double biot = 0.0;
  std::vector<double> mu, coef;  // psi = sum coef_n J0(mu_n r)

  double eq(double x) const {
    return robin ? biot * std::cyl_bessel_j(0.0, x) - x * std::cyl_bessel_j(1.0, x) : std::cyl_bessel_j(0.0, x);
  }
  void init(int terms) {
    // Roots by bracketing on a fine grid and bisection.
    double x0 = 1e-6, f0 = eq(x0);
    for (double x = 0.01; int(mu.size()) < terms; x += 0.01) {
      const double f = eq(x);
      if ((f0 < 0) != (f < 0)) {
        double a = x - 0.01, b = x;
        for (int i = 0; i < 80; ++i) {
          const double c = 0.5 * (a + b);
          ((eq(a) < 0) != (eq(c) < 0) ? b : a) = c;
        }
        mu.push_back(0.5 * (a + b) / radius);
      }
      f0 = f;
    }
    // coef_n = int psi J0 r dr / int J0^2 r dr, Gauss-Legendre on [0, R] (64 panels x 8 points).
    static const double gx[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290, -0.1834346424956498,
                                 0.1834346424956498, 0.5255324099163290, 0.7966664774136267, 0.9602898564975363};
    static const double gw[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873, 0.3626837833783620,
                                 0.3626837833783620, 0.3137066458778873, 0.2223810344533745, 0.1012285362903763};
    for (double m : mu) {
      double num = 0.0;
      const int panels = 256;
      for (int p = 0; p < panels; ++p)
        for (int i = 0; i < 8; ++i) {
          const double h = radius / panels, r = (p + 0.5 + 0.5 * gx[i]) * h;
          const double psi = 2.0 / (std::numbers::pi * beam * beam) * std::exp(-2.0 * r * r / (beam * beam));
          num += 0.5 * h * gw[i] * psi * std::cyl_bessel_j(0.0, m * r) * r;
        }
      const double x = m * radius, j0 = std::cyl_bessel_j(0.0, x), j1 = std::cyl_bessel_j(1.0, x);
      const double norm = 0.5 * radius * radius * (j0 * j0 + j1 * j1);  // int_0^R J0(mu r)^2 r dr
      coef.push_back(num / norm);
    }
  }
  // w and dw/dr at (r, t).
  void at(double r, double t, double* w, double* wr) const {
    *w = *wr = 0.0;
    for (std::size_t n = 0; n < mu.size(); ++n) {
      const double rate = alpha * mu[n] * mu[n];
      const double a = q * coef[n] * -std::expm1(-rate * t) / rate;
      *w += a * std::cyl_bessel_j(0.0, mu[n] * r);
      *wr -= a * mu[n] * std::cyl_bessel_j(1.0, mu[n] * r);
    }
  }
};

constexpr double kPower = 0.05;  // W
constexpr double kBeam = 1.0e-3;
constexpr double kRadius = 5e-3;

BesselDisc bessel(bool robin, double h_wall) {
  BesselDisc b;
  b.radius = kRadius;
  b.beam = kBeam;
  b.q = kWater.absorption * kPower / kWater.heat_capacity();
  b.alpha = kWater.diffusivity();
  b.robin = robin;
  b.biot = h_wall * kRadius / kWater.conductivity;
  b.init(60);
  return b;
}

struct Errors {
  double value = 0.0, gradient = 0.0;  // max relative over the probe points
};

// The FE model on the disc against the series after t_end: errors relative to
// the peak temperature and the peak radial gradient.
Errors disc_errors(const ms::MeshFeThermalModel& model, const BesselDisc& b, double t_end) {
  double wmax = 0.0, gmax = 0.0;
  for (double r = 0.0; r < kRadius; r += 0.05e-3) {
    double w, wr;
    b.at(r, t_end, &w, &wr);
    wmax = std::max(wmax, std::abs(w));
    gmax = std::max(gmax, std::abs(wr));
  }
  Errors e;
  for (double r = 0.2e-3; r <= 4.0e-3; r += 0.25e-3)
    for (double th : {0.3, 1.9, 4.0}) {
      const Vec2 x = r * Vec2(std::cos(th), std::sin(th));
      double w, wr;
      b.at(r, t_end, &w, &wr);
      e.value = std::max(e.value, std::abs(model.temperature_at(x) - w) / wmax);
      const Vec2 g = model.gradient_at(x);
      e.gradient = std::max(e.gradient, (g - wr * x / r).norm() / gmax);
    }
  return e;
}

std::unique_ptr<ms::MeshFeThermalModel> run_disc(std::shared_ptr<const ms::Mesh2D> mesh, const ms::MeshFeOptions& o,
                                                 double dt, double t_end) {
  std::string error;
  auto m = ms::MeshFeThermalModel::Create(kWater, ms::LaserBeam{kBeam}, std::move(mesh), o, &error);
  EXPECT_TRUE(m) << error;
  const int steps = int(std::lround(t_end / dt));
  for (int k = 0; k < steps; ++k) m->step(dt, Vec2::Zero(), Vec2::Zero(), kPower, kPower);
  return m;
}

}  // namespace

// ---------------------------------------------------------------------------
// Mesh and reader

TEST(Mesh2D, DiscGeneratorCoversTheDiscWithPositiveCells) {
  const auto m = disc(5e-3, 0.2e-3);
  // Area of the inscribed polygon: within (h/R)^2 of pi R^2.
  EXPECT_NEAR(m->area(), std::numbers::pi * 25e-6, 25e-6 * 0.01);
  EXPECT_LT(m->max_edge(), 0.2e-3 * 1.8);
  EXPECT_GT(m->min_edge(), 0.2e-3 * 0.4);
  EXPECT_TRUE(m->contains(Vec2(4.9e-3, 0.0)));
  EXPECT_FALSE(m->contains(Vec2(5.1e-3, 0.0)));
  EXPECT_FALSE(m->contains(Vec2(3.6e-3, 3.6e-3)));  // |x| = 5.09 mm
  // Every node on the boundary lies on the circle.
  for (std::size_t i = 0; i < m->node_count(); ++i)
    if (m->on_boundary(i)) {
      EXPECT_NEAR(m->nodes()[i].norm(), 5e-3, 1e-12);
    }
}

TEST(Mesh2D, RectangleQuadsGiveRectMeshMatrices) {
  const ms::Box box{{0, 0}, {4e-3, 3e-3}};
  ms::RectMesh r;
  std::string error;
  ASSERT_TRUE(ms::RectMesh::Create(box, 0.25e-3, &r, &error));
  auto m = std::make_shared<ms::Mesh2D>();
  ASSERT_TRUE(ms::Mesh2D::Rectangle(box, 0.25e-3, false, m.get(), &error));
  const ms::MeshSpace space(m, ms::WallCondition::kDirichlet);
  ASSERT_EQ(space.free_count(), r.free_count());
  Eigen::SparseMatrix<double> mm, kk;
  space.matrices(0.0, &mm, &kk);
  EXPECT_LT(Eigen::MatrixXd(mm - r.mass()).cwiseAbs().maxCoeff(), 1e-22);
  EXPECT_LT(Eigen::MatrixXd(kk - r.stiffness()).cwiseAbs().maxCoeff(), 1e-13);
  // Loads and recovered gradients likewise.
  const Vec2 x(1.37e-3, 1.71e-3);
  const auto a = space.restrict(m->gaussian_load_quadrature(x, 0.6e-3));
  const auto b = r.gaussian_load_quadrature(x, 0.6e-3);
  std::vector<double> da(r.free_count(), 0.0), db(r.free_count(), 0.0);
  for (auto [i, v] : a) da[std::size_t(i)] += v;
  for (auto [i, v] : b) db[std::size_t(i)] += v;
  for (std::size_t i = 0; i < da.size(); ++i) EXPECT_NEAR(da[i], db[i], 1e-12 * 2.0 / (0.36e-6 * 3.14));
  std::vector<double> w(r.free_count());
  std::mt19937_64 rng(1);
  for (double& v : w) v = std::uniform_real_distribution<double>(-1, 1)(rng);
  for (const Vec2& p : {Vec2(0.1e-3, 0.2e-3), Vec2(2.07e-3, 1.61e-3), Vec2(3.93e-3, 2.96e-3)}) {
    EXPECT_NEAR(space.value_at(w, p), r.value_at(w, p), 1e-12);
    EXPECT_LT((space.gradient_at(w, p, ms::FeGradient::kRecovered) - r.recovered_gradient_at(w, p)).norm(), 1e-8);
    EXPECT_LT((space.gradient_at(w, p, ms::FeGradient::kElement) - r.gradient_at(w, p)).norm(), 1e-8);
  }
}

TEST(Mesh2D, MassIntegratesAreaAndStiffnessAnnihilatesConstantsOnGmshMeshes) {
  for (const char* f : {"disc_r5.msh", "disc_r5_v41.msh", "disc_r5_clockwise.msh", "square_quads.msh"}) {
    ms::Mesh2D m;
    std::string error;
    ASSERT_TRUE(ms::read_gmsh(kData + f, 1e-3, &m, &error)) << f << ": " << error;
    Eigen::SparseMatrix<double> mm, kk, gg;
    m.assemble(&mm, &kk, &gg);
    const Eigen::VectorXd one = Eigen::VectorXd::Ones(mm.rows());
    EXPECT_NEAR(one.dot(mm * one), m.area(), 1e-15) << f;
    EXPECT_LT((kk * one).cwiseAbs().maxCoeff(), 1e-9) << f;
    double perimeter = 0.0;
    for (const auto& e : m.boundary_edges()) perimeter += (m.nodes()[std::size_t(e[0])] - m.nodes()[std::size_t(e[1])]).norm();
    EXPECT_NEAR(one.dot(gg * one), perimeter, 1e-15) << f;
    if (std::string(f) == "square_quads.msh") {
      EXPECT_EQ(m.cell_count(), 64u);
      EXPECT_NEAR(m.area(), 16e-6, 1e-18);
    } else {
      EXPECT_EQ(m.node_count(), 414u) << f;
      EXPECT_EQ(m.cell_count(), 762u) << f;
      EXPECT_NEAR(m.area(), std::numbers::pi * 25e-6, 0.01 * 25e-6) << f;
      EXPECT_NEAR(perimeter, 2 * std::numbers::pi * 5e-3, 0.01 * 5e-3) << f;
    }
  }
}

TEST(Mesh2D, FastGaussianLoadEqualsItsNaiveTwinAndIntegratesTheBeam) {
  // Random spots on triangles (the disc, also beside and beyond its wall)
  // and quadrilaterals, beams from 0.3 to 2 mm: the fast load's entries equal
  // the naive twin's to rounding (the same cell sums in another order), and
  // far from the wall they add up to the beam's one watt (2.65: integral of
  // psi = 1), to the quadrature's accuracy.
  std::mt19937_64 rng(1224);
  // The two meshes alternate (the fast load's per-thread scratch follows the
  // mesh), and the graded dish (the plant's) follows them.
  const std::string dish = MARANGONI_SOURCE_DIR "/scenarios/meshes/dish_sec45.msh";
  for (const std::string& f : {kData + "disc_r5.msh", kData + "square_quads.msh", kData + "disc_r5.msh", dish}) {
    ms::Mesh2D m;
    std::string error;
    ASSERT_TRUE(ms::read_gmsh(f, 1e-3, &m, &error)) << f << ": " << error;
    const bool disc = f.ends_with("disc_r5.msh");
    const int trials = f == dish ? 20 : 200;
    for (int trial = 0; trial < trials; ++trial) {
      const double rl = std::uniform_real_distribution<double>(0.3e-3, 2e-3)(rng);
      const Vec2 x = f == dish ? Vec2(std::uniform_real_distribution<double>(-8e-3, 8e-3)(rng),
                                      std::uniform_real_distribution<double>(-8e-3, 8e-3)(rng))
                     : disc ? Vec2(std::uniform_real_distribution<double>(-7e-3, 7e-3)(rng),
                                 std::uniform_real_distribution<double>(-7e-3, 7e-3)(rng))
                          : Vec2(std::uniform_real_distribution<double>(-1e-3, 5e-3)(rng),
                                 std::uniform_real_distribution<double>(-1e-3, 5e-3)(rng));
      const ms::SparseLoad fast = m.gaussian_load_quadrature(x, rl);
      const ms::SparseLoad naive = m.gaussian_load_quadrature_naive(x, rl);
      double peak = 0.0, total = 0.0;
      for (const auto& [i, v] : naive) peak = std::max(peak, std::abs(v));
      // Entries near the 1e-12 cut may fall on either side of it.
      std::map<int, double> a(fast.begin(), fast.end()), b(naive.begin(), naive.end());
      for (int node = 0; node < int(m.node_count()); ++node) {
        const double va = a.count(node) ? a[node] : 0.0, vb = b.count(node) ? b[node] : 0.0;
        ASSERT_LE(std::abs(va - vb), 1e-14 * peak + 1.01e-12 * peak * double((a.count(node) != b.count(node))))
            << f << " trial " << trial << " node " << node;
        total += va;
      }
      ASSERT_TRUE(std::is_sorted(fast.begin(), fast.end())) << f << " trial " << trial;
      if (disc && x.norm() + 4.0 * rl < 5e-3 * 0.98) {
        EXPECT_NEAR(total, 1.0, 2e-3) << f << " trial " << trial;
      }
    }
  }
}

TEST(Mesh2D, MalformedGmshFilesNameTheLineAndTheReason) {
  // Line numbers from tests/data/meshes/README.md (written independently of the reader).
  const struct {
    const char* file;
    int line;
    const char* reason;
  } cases[] = {
      {"bad_truncated.msh", 206, "file ends"},
      {"bad_node_ref.msh", 161, "references node 90"},
      {"bad_inverted.msh", 177, "element 75: it is oriented clockwise"},
      {"bad_degenerate.msh", 204, "degenerate"},
      {"bad_nan.msh", 54, "not a finite number"},
      {"bad_text.msh", 69, "numbers"},
      {"bad_binary.msh", 2, "binary"},
      {"bad_version.msh", 2, "version 3"},
      {"bad_tri6.msh", 102, "6-node second-order triangle"},
      {"bad_3d.msh", 84, "z = 0.5"},
      {"bad_empty.msh", 5, "no nodes"},
      {"bad_count.msh", 100, "count says 94"},
      {"bad_overlap.msh", 279, "more than two cells"},
  };
  for (const auto& c : cases) {
    ms::Mesh2D m;
    std::string error;
    EXPECT_FALSE(ms::read_gmsh(kData + c.file, 1e-3, &m, &error)) << c.file;
    EXPECT_NE(error.find(std::string(c.file) + ":" + std::to_string(c.line) + ": "), std::string::npos)
        << c.file << " -> " << error;
    EXPECT_NE(error.find(c.reason), std::string::npos) << c.file << " -> " << error;
  }
  ms::Mesh2D m;
  std::string error;
  EXPECT_FALSE(ms::read_gmsh(kData + "no_such_file.msh", 1e-3, &m, &error));
  EXPECT_NE(error.find("cannot open"), std::string::npos);
}

TEST(Mesh2D, LocatesPointsAndReproducesLinearFieldsExactly) {
  ms::Mesh2D m;
  std::string error;
  ASSERT_TRUE(ms::read_gmsh(kData + "disc_r5.msh", 1e-3, &m, &error)) << error;
  auto shared = std::make_shared<ms::Mesh2D>(m);
  const ms::MeshSpace space(shared, ms::WallCondition::kRobin);  // all nodes free
  std::vector<double> w(space.free_count());
  auto f = [](const Vec2& p) { return 2.0 + 300.0 * p.x() - 700.0 * p.y(); };
  for (std::size_t i = 0; i < w.size(); ++i) w[i] = f(m.nodes()[std::size_t(space.node_of(i))]);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-5e-3, 5e-3);
  int inside = 0;
  for (int n = 0; n < 2000; ++n) {
    const Vec2 x(u(rng), u(rng));
    ms::CellPoint p;
    if (!m.locate(x, &p)) {
      EXPECT_GT(x.norm(), 4.9e-3);  // the polygon is inscribed in the circle
      continue;
    }
    ++inside;
    EXPECT_NEAR(space.value_at(w, x), f(x), 1e-12);
    // Both gradients are exact for a linear field (recovery averages exact gradients).
    EXPECT_LT((space.gradient_at(w, x, ms::FeGradient::kElement) - Vec2(300, -700)).norm(), 1e-9);
    EXPECT_LT((space.gradient_at(w, x, ms::FeGradient::kRecovered) - Vec2(300, -700)).norm(), 1e-9);
  }
  EXPECT_GT(inside, 1400);
}

// ---------------------------------------------------------------------------
// FE against the Bessel series

TEST(MeshFe, DiscConvergesToTheBesselSeriesAtSecondOrderInH) {
  const BesselDisc b = bessel(false, 0.0);
  const double t = 2.0;
  std::vector<Errors> e;
  for (double h : {0.4e-3, 0.2e-3, 0.1e-3}) e.push_back(disc_errors(*run_disc(disc(kRadius, h), {}, 0.01, t), b, t));
  for (std::size_t i = 0; i < e.size(); ++i)
    std::printf("h = %.2f mm: temperature %.3e, gradient %.3e (relative to the peaks)\n", 0.4 / double(1 << i),
                e[i].value, e[i].gradient);
  const double order_w = std::log2(e[1].value / e[2].value), order_g = std::log2(e[1].gradient / e[2].gradient);
  std::printf("orders: temperature %.2f, gradient %.2f\n", order_w, order_g);
  EXPECT_GT(order_w, 1.7);
  // The recovered gradient on this unstructured (ring-zipped) mesh: ~1.5, between
  // the element gradient's first order and the uniform grid's second.
  EXPECT_GT(order_g, 1.3);
  EXPECT_LT(e[2].value, 2.5e-3);
  EXPECT_LT(e[2].gradient, 4e-2);
}

TEST(MeshFe, CrankNicolsonIsSecondOrderInDt) {
  // Against the same mesh's solution at a small dt (the time error alone).
  const auto mesh = disc(kRadius, 0.25e-3);
  const double t = 1.0;
  const auto ref = run_disc(mesh, {}, 1e-3, t);
  std::vector<double> err;
  for (double dt : {0.1, 0.05, 0.025}) {
    const auto m = run_disc(mesh, {}, dt, t);
    Eigen::Map<const Eigen::VectorXd> a(m->state().data(), Eigen::Index(m->state().size())),
        r(ref->state().data(), Eigen::Index(ref->state().size()));
    err.push_back((a - r).cwiseAbs().maxCoeff() / r.cwiseAbs().maxCoeff());
  }
  std::printf("dt errors %.3e %.3e %.3e, orders %.2f %.2f\n", err[0], err[1], err[2], std::log2(err[0] / err[1]),
              std::log2(err[1] / err[2]));
  EXPECT_GT(std::log2(err[1] / err[2]), 1.8);
}

TEST(MeshFe, RobinWallMatchesItsBesselSeriesAndLosesHeatThroughTheWall) {
  const double hw = 200.0;  // W/(m^2 K): Bi = h R / k = 1.67
  const BesselDisc b = bessel(true, hw);
  ms::MeshFeOptions o;
  o.wall = ms::WallCondition::kRobin;
  o.wall_heat_transfer = hw;
  // 60 s: the heat has reached the wall (diffusion length 2.9 mm).
  const double t = 60.0;
  std::vector<Errors> e;
  std::vector<std::unique_ptr<ms::MeshFeThermalModel>> runs;
  for (double h : {0.2e-3, 0.1e-3}) {
    runs.push_back(run_disc(disc(kRadius, h), o, 0.05, t));
    e.push_back(disc_errors(*runs.back(), b, t));
  }
  std::printf("Robin: h = 0.2 mm %.3e / %.3e, 0.1 mm %.3e / %.3e\n", e[0].value, e[0].gradient, e[1].value,
              e[1].gradient);
  EXPECT_GT(std::log2(e[0].value / e[1].value), 1.7);
  EXPECT_LT(e[1].value, 2.5e-3);
  // Near the wall the Robin field differs from the Dirichlet one, and the FE
  // model follows the Robin series there.
  const BesselDisc dirichlet = bessel(false, 0.0);
  const Vec2 x(4.6e-3, 0.0);
  double wr, wd, unused;
  b.at(4.6e-3, t, &wr, &unused);
  dirichlet.at(4.6e-3, t, &wd, &unused);
  std::printf("at r = 4.6 mm: Robin series %.4e K, Dirichlet series %.4e K, FE (Robin) %.4e K\n", wr, wd,
              runs.back()->temperature_at(x));
  EXPECT_GT(wr - wd, 0.5 * wd);
  EXPECT_LT(std::abs(runs.back()->temperature_at(x) - wr), 0.02 * (wr - wd));
  // Insulated (h_w = 0): the discrete heat is exactly the absorbed energy.
  o.wall_heat_transfer = 0.0;
  const auto m = run_disc(disc(kRadius, 0.3e-3), o, 0.01, 1.0);
  double per_watt = 0.0;  // the discrete load's total (the quadrature of psi)
  for (const auto& [i, v] : m->load_at(Vec2::Zero())) per_watt += v;
  EXPECT_NEAR(per_watt, kWater.absorption * kWater.thickness, 1e-6 * kWater.absorption * kWater.thickness);
  const double absorbed = per_watt * kPower * 1.0;
  EXPECT_NEAR(m->heat_content(), absorbed, 1e-12 * absorbed);
}

TEST(MeshFe, QuadRectangleEqualsTheRectangleFeModel) {
  const ms::Box box{{0, 0}, {6e-3, 4e-3}};
  auto mesh = std::make_shared<ms::Mesh2D>();
  std::string error;
  ASSERT_TRUE(ms::Mesh2D::Rectangle(box, 0.2e-3, false, mesh.get(), &error));
  auto a = ms::MeshFeThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, mesh, {}, &error);
  ms::FeOptions fo;
  fo.element_size = 0.2e-3;
  auto b = ms::FeThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, box, fo, &error);
  ASSERT_TRUE(a && b);
  for (int k = 0; k < 100; ++k) {
    const Vec2 from(1.5e-3 + 2e-5 * k, 2e-3), to(1.5e-3 + 2e-5 * (k + 1), 2e-3);
    a->step(0.01, from, to, 0.1, 0.1);
    b->step(0.01, from, to, 0.1, 0.1);
  }
  const Vec2 x(2.9e-3, 2.3e-3);
  EXPECT_NEAR(a->temperature_at(x), b->temperature_at(x), 1e-10 * b->temperature_at(x));
  EXPECT_LT((a->gradient_at(x) - b->gradient_at(x)).norm(), 1e-9 * b->gradient_at(x).norm());
}

// ---------------------------------------------------------------------------
// Modal reduction

namespace {

void drive(ms::ThermalModel& m, int steps) {
  for (int k = 0; k < steps; ++k) {
    const double t0 = 0.02 * k, t1 = 0.02 * (k + 1);
    auto at = [](double t) { return Vec2(1.5e-3 * std::cos(0.8 * t), 1.2e-3 * std::sin(1.1 * t)); };
    m.step(0.02, at(t0), at(t1), k < steps / 2 ? 0.05 : 0.0, k + 1 < steps / 2 ? 0.05 : 0.0);
  }
}

// The forecast (free part + each candidate's response from rest) against
// clones of the model stepped with that candidate's laser.
void expect_forecast_equals_stepping(const ms::ThermalModel& m) {
  const ms::Horizon h{0.03, 20, std::vector<double>(10, 0.04)};
  const auto f = m.forecast(h);
  const std::vector<Vec2> lasers = {Vec2(0.5e-3, 0.2e-3), Vec2(-1.0e-3, 0.8e-3)};
  const std::vector<double> scale = {1.0, 0.5};
  auto batch = f->begin(lasers, scale);
  std::vector<std::unique_ptr<ms::ThermalModel>> clones;
  for (std::size_t c = 0; c < 2; ++c) clones.push_back(m.clone());
  std::vector<Vec2> droplet = {Vec2(1.0e-3, 0.0), Vec2(-0.3e-3, -0.9e-3)}, grad(2);
  std::vector<double> temp(2);
  for (int k = 1; k <= h.steps; ++k) {
    batch->at_step(k, droplet, grad, temp);
    for (std::size_t c = 0; c < 2; ++c) {
      const double p = k - 1 < 10 ? 0.04 * scale[c] : 0.0;
      clones[c]->step(h.step, lasers[c], lasers[c], p, p);
      EXPECT_NEAR(temp[c], clones[c]->temperature_at(droplet[c]), 1e-9 * (1 + std::abs(temp[c]))) << k;
      EXPECT_LT((grad[c] - clones[c]->gradient_at(droplet[c])).norm(), 1e-8 * (1 + grad[c].norm())) << k;
    }
  }
}

}  // namespace

TEST(Modal, AllModesEqualCholmodCrankNicolsonOnTheDisc) {
  for (auto wall : {ms::WallCondition::kDirichlet, ms::WallCondition::kRobin}) {
    const auto mesh = disc(3e-3, 0.25e-3);
    ms::MeshFeOptions fo;
    fo.wall = wall;
    fo.wall_heat_transfer = 150.0;
    ms::ModalOptions mo;
    mo.wall = wall;
    mo.wall_heat_transfer = 150.0;
    std::string error;
    auto fe = ms::MeshFeThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, mesh, fo, &error);
    auto modal = ms::ModalThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, mesh, mo, &error);
    ASSERT_TRUE(fe && modal) << error;
    EXPECT_EQ(modal->modes(), fe->state().size());
    drive(*fe, 150);
    drive(*modal, 150);
    const std::vector<double> w = modal->nodal_field();
    double diff = 0.0, peak = 0.0;
    for (std::size_t i = 0; i < w.size(); ++i) {
      diff = std::max(diff, std::abs(w[i] - fe->state()[i]));
      peak = std::max(peak, std::abs(fe->state()[i]));
    }
    std::printf("%s: all %zu modes against CHOLMOD CN: max |dw| / max |w| = %.2e\n",
                wall == ms::WallCondition::kRobin ? "Robin" : "Dirichlet", modal->modes(), diff / peak);
    EXPECT_LT(diff / peak, 1e-6);
    const Vec2 x(0.7e-3, -0.4e-3);
    EXPECT_NEAR(modal->temperature_at(x), fe->temperature_at(x), 1e-6 * peak);
    EXPECT_LT((modal->gradient_at(x) - fe->gradient_at(x)).norm(), 1e-6 * fe->gradient_at(x).norm());
    EXPECT_EQ(modal->truncation_bound(), 0.0);
  }
}

TEST(Modal, TruncationErrorIsWithinItsBound) {
  const auto mesh = disc(3e-3, 0.25e-3);
  std::string error;
  for (auto step : {ms::ModalStep::kCrankNicolson, ms::ModalStep::kExponential}) {
    ms::ModalOptions mo;
    mo.time_step = step;
    auto full = ms::ModalThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, mesh, mo, &error);
    ASSERT_TRUE(full) << error;
    drive(*full, 150);
    for (std::size_t m : {20u, 80u, 300u}) {
      mo.basis.modes = m;
      auto cut = ms::ModalThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, mesh, mo, &error);
      ASSERT_TRUE(cut) << error;
      drive(*cut, 150);
      // Modes decouple: the truncated model's kept coefficients are the full
      // model's, so the error's Mbar-norm is the norm of the discarded ones.
      const Eigen::VectorXd& a = full->coefficients();
      EXPECT_LT((cut->coefficients() - a.head(Eigen::Index(m))).norm(), 1e-12 * a.norm());
      const double err = a.tail(a.size() - Eigen::Index(m)).norm();
      std::printf("%s, %zu of %zu modes: |error|_M = %.3e K m, bound %.3e (%.1fx)\n",
                  step == ms::ModalStep::kExponential ? "exponential" : "CN", m, full->modes(), err,
                  cut->truncation_bound(), cut->truncation_bound() / err);
      EXPECT_LE(err, cut->truncation_bound());
      if (m == 20) {
        EXPECT_LT(cut->truncation_bound(), 100 * err);  // and not vacuous
      }
    }
  }
}

TEST(Modal, SpectraShiftInvertMatchesTheDenseEigensolver) {
  const auto mesh = disc(3e-3, 0.25e-3);
  const ms::MeshSpace space(mesh, ms::WallCondition::kDirichlet);
  std::string error;
  ms::ModalBasisOptions dense, lanczos;
  lanczos.modes = 60;
  lanczos.dense_limit = 0;
  const auto a = ms::compute_modal_basis(space, 0.0, dense, nullptr, &error);
  ms::ModalBasisSummary summary;
  const auto b = ms::compute_modal_basis(space, 0.0, lanczos, &summary, &error);
  ASSERT_TRUE(a && b) << error;
  EXPECT_EQ(summary.solver, "spectra shift-invert");
  for (Eigen::Index i = 0; i < 60; ++i) EXPECT_NEAR(b->lambda[i], a->lambda[i], 1e-9 * a->lambda[i]);
  // Mbar-orthonormal.
  Eigen::SparseMatrix<double> mm, kk;
  space.matrices(0.0, &mm, &kk);
  const Eigen::MatrixXd phi = b->phi;
  const Eigen::MatrixXd gram = phi.transpose() * (mm * phi);
  EXPECT_LT((gram - Eigen::MatrixXd::Identity(60, 60)).cwiseAbs().maxCoeff(), 1e-9);
  // The lowest Dirichlet eigenvalue of the disc: (j_01 / R)^2, j_01 = 2.404826.
  EXPECT_NEAR(a->lambda[0], std::pow(2.404825557695773 / 3e-3, 2), 0.01 * a->lambda[0]);
  // The bound on the largest eigenvalue holds.
  EXPECT_GE(a->lambda_max, a->lambda[a->lambda.size() - 1]);
}

TEST(Modal, CacheRoundTripsAndIsKeyedByTheMesh) {
  const auto dir = std::filesystem::temp_directory_path() / ("marangoni_modes_" + std::to_string(::getpid()));
  const auto mesh = disc(3e-3, 0.3e-3);
  const ms::MeshSpace space(mesh, ms::WallCondition::kDirichlet);
  ms::ModalBasisOptions o;
  o.modes = 30;
  o.cache_dir = dir.string();
  std::string error;
  ms::ModalBasisSummary s1, s2, s3;
  const auto a = ms::compute_modal_basis(space, 0.0, o, &s1, &error);
  const auto b = ms::compute_modal_basis(space, 0.0, o, &s2, &error);
  ASSERT_TRUE(a && b) << error;
  EXPECT_FALSE(s1.from_cache);
  EXPECT_TRUE(s2.from_cache);
  EXPECT_EQ(a->lambda, b->lambda);
  EXPECT_EQ(Eigen::MatrixXd(a->phi), Eigen::MatrixXd(b->phi));
  // Another mesh (or wall) misses the cache.
  const ms::MeshSpace other(disc(3e-3, 0.31e-3), ms::WallCondition::kDirichlet);
  ASSERT_TRUE(ms::compute_modal_basis(other, 0.0, o, &s3, &error));
  EXPECT_FALSE(s3.from_cache);
  std::filesystem::remove_all(dir);
}

TEST(Modal, QuadRectangleEqualsTheDstSpectralModel) {
  const ms::Box box{{0, 0}, {4e-3, 3e-3}};
  auto mesh = std::make_shared<ms::Mesh2D>();
  std::string error;
  ASSERT_TRUE(ms::Mesh2D::Rectangle(box, 0.25e-3, false, mesh.get(), &error));
  auto modal = ms::ModalThermalModel::Create(kWater, ms::LaserBeam{0.7e-3}, mesh, {}, &error);
  ms::SpectralOptions so;
  so.element_size = 0.25e-3;
  auto dst = ms::SpectralThermalModel::Create(kWater, ms::LaserBeam{0.7e-3}, box, so, &error);
  ASSERT_TRUE(modal && dst) << error;
  // The closed-form eigenvalues (spectral_model.h) are the dense solver's.
  std::vector<double> closed;
  const int nx = 16, ny = 12;
  auto l1 = [](int p, int n, double h) {
    const double t = std::numbers::pi * p / n;
    return 6 * (1 - std::cos(t)) / (h * h * (2 + std::cos(t)));
  };
  for (int q = 1; q < ny; ++q)
    for (int p = 1; p < nx; ++p) closed.push_back(l1(p, nx, 0.25e-3) + l1(q, ny, 0.25e-3));
  std::sort(closed.begin(), closed.end());
  for (std::size_t i = 0; i < closed.size(); ++i)
    EXPECT_NEAR(modal->basis().lambda[Eigen::Index(i)], closed[i], 1e-10 * closed[i]);
  for (int k = 0; k < 80; ++k) {
    const Vec2 from(1.0e-3 + 2e-5 * k, 1.4e-3), to(1.0e-3 + 2e-5 * (k + 1), 1.4e-3);
    modal->step(0.01, from, to, 0.05, 0.05);
    dst->step(0.01, from, to, 0.05, 0.05);
  }
  for (const Vec2& x : {Vec2(2.1e-3, 1.7e-3), Vec2(0.3e-3, 2.8e-3)}) {
    EXPECT_NEAR(modal->temperature_at(x), dst->temperature_at(x), 1e-10 * dst->temperature_at(Vec2(2.1e-3, 1.7e-3)));
    EXPECT_LT((modal->gradient_at(x) - dst->gradient_at(x)).norm(), 1e-9 * dst->gradient_at(Vec2(2.1e-3, 1.7e-3)).norm());
  }
}

TEST(Modal, ForecastEqualsSteppingTheModel) {
  // The forecast's candidate (free part + own response) against a clone
  // stepped with that candidate's laser, on the obstacle-free small disc.
  const auto mesh = disc(3e-3, 0.3e-3);
  ms::ModalOptions mo;
  mo.basis.modes = 120;
  std::string error;
  auto m = ms::ModalThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, mesh, mo, &error);
  ASSERT_TRUE(m) << error;
  drive(*m, 40);
  expect_forecast_equals_stepping(*m);
}

// What a hostile tester found (issue 17 review): each a small file written here.
TEST(Mesh2D, HostileGmshFilesAreRefusedWithTheirLine) {
  const auto dir = std::filesystem::temp_directory_path() / ("marangoni_mesh_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  // A 2 x 2 mm square of 8 triangles round a centre node 5 (tags 1..9).
  const std::string head = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n9\n"
                           "1 0 0 0\n2 1 0 0\n3 2 0 0\n4 0 1 0\n5 1 1 0\n6 2 1 0\n7 0 2 0\n8 1 2 0\n9 2 2 0\n$EndNodes\n";
  const std::string cells = "1 2 0 1 2 5\n2 2 0 1 5 4\n3 2 0 2 3 6\n4 2 0 2 6 5\n5 2 0 4 5 8\n6 2 0 4 8 7\n"
                            "7 2 0 5 6 9\n8 2 0 5 9 8\n";
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name, std::ios::binary) << text;
    return (dir / name).string();
  };
  const struct {
    const char* name;
    std::string text;
    const char* expect;
  } cases[] = {
      {"good.msh", head + "$Elements\n8\n" + cells + "$EndElements\n", ""},
      // A triangle over four others, sharing no edge with them.
      {"overlap.msh", head + "$Elements\n9\n" + cells + "9 2 0 1 3 9\n$EndElements\n", ":26: element 9: it overlaps"},
      {"cr_only.msh", "$MeshFormat\r2.2 0 8\r$EndMeshFormat\r", ":1: a carriage return"},
      {"v40.msh", "$MeshFormat\n4 0 8\n$EndMeshFormat\n", ":2: MSH version 4 is not supported"},
      {"dup_tag.msh", head + "$Elements\n8\n" + cells.substr(0, cells.size() - 12) + "7 2 0 5 9 8\n$EndElements\n",
       ":25: element tag 7 appears twice"},
      {"tag0.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n0 0 0 0\n$EndNodes\n", ":6: the node tag 0"},
      {"line_ref.msh", head + "$Elements\n9\n" + cells + "9 1 0 1 99\n$EndElements\n", ":26: element 9 references node 99"},
      {"nul.msh", std::string("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0\0 0 0\n$EndNodes\n", 62),
       ":6: a NUL byte"},
      {"garbage_header.msh", "$Mesh Format with spaces\n", ":1: expected a section header"},
  };
  for (const auto& c : cases) {
    ms::Mesh2D m;
    std::string error;
    const bool ok = ms::read_gmsh(write(c.name, c.text), 1e-3, &m, &error);
    if (std::string(c.expect).empty()) {
      EXPECT_TRUE(ok) << c.name << ": " << error;
      EXPECT_EQ(m.cell_count(), 8u);
    } else {
      EXPECT_FALSE(ok) << c.name;
      EXPECT_NE(error.find(std::string(c.name) + c.expect), std::string::npos) << c.name << " -> " << error;
    }
  }
  std::filesystem::remove_all(dir);
}

TEST(MeshFe, ForecastEqualsSteppingTheModel) {
  // The multi-RHS forecast (free part + each candidate's response from rest)
  // against clones of the model stepped with that candidate's laser.
  std::string error;
  auto m = ms::MeshFeThermalModel::Create(kWater, ms::LaserBeam{0.8e-3}, disc(3e-3, 0.3e-3), {}, &error);
  ASSERT_TRUE(m) << error;
  drive(*m, 40);
  expect_forecast_equals_stepping(*m);
}

// Issue 11, "Hardening": no subnormal numbers on the hot paths.
//
// Intel cores take a microcode assist of ~100-150 cycles for every SSE/AVX
// operation that reads a subnormal operand (or rounds to one); AMD cores
// mostly do not, so timing cannot tell here. These tests do not time: they
// count subnormal values (their bits) in the state and read MXCSR's sticky
// "denormal operand" flag (DE, set by any instruction that consumed one while
// DAZ was off), which every x86 vendor raises alike. Each case first runs the
// path without its remedy (the spectral model with coefficient_cutoff = 0,
// the FE model without FTZ/DAZ, the old pulse-term formula) and requires
// subnormals there: the witness that the case reaches the regime at all.
// Then, with the remedy: none, and the field equal to the unprotected one to
// 1e-12 relative wherever that one is normal.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>

#include "marangoni/kernels/float_env.h"
#include "marangoni/kernels/parallel_for.h"
#include "marangoni/kernels/pulse_simd.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace {

namespace mk = marangoni::kernels;
namespace ms = marangoni::solvers;
using ms::Vec2;
constexpr double mm = 1e-3;

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};  // Tab. 3.2, 3.3
const ms::Box kTab45{{0, 0}, {16 * mm, 12 * mm}};                     // Tab. 4.5
const Vec2 kCentre(8 * mm, 6 * mm);

double max_abs(std::span<const double> v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

// |a_i - b_i| <= rel |b_i| wherever b_i is normal; where b_i is subnormal or
// zero, |a_i| below DBL_MIN. Returns the worst relative difference.
double worst_relative(std::span<const double> a, std::span<const double> b) {
  double worst = 0.0;
  for (std::size_t i = 0; i < b.size(); ++i) {
    if (std::abs(b[i]) >= DBL_MIN) {
      worst = std::max(worst, std::abs(a[i] - b[i]) / std::abs(b[i]));
    } else {
      EXPECT_LT(std::abs(a[i]), DBL_MIN) << "entry " << i;
    }
  }
  return worst;
}

// These tests read MXCSR's denormal-operand flag, raised by AMD and Intel
// alike; the project builds for x86-64 (Debian amd64) only, so a build
// elsewhere is refused here rather than skipped at run time.
#if !MARANGONI_HAS_MXCSR
#error "tests/subnormal_test.cc needs x86 MXCSR (the project targets x86-64)"
#endif

// ---- The FTZ/DAZ guard ------------------------------------------------------

TEST(DenormalMode, GuardSetsFlushesAndRestoresTheCallersBits) {
  ASSERT_EQ(mk::denormal_mode(), 0u) << "tests start with subnormals on";
  volatile double smallest_normal = DBL_MIN;
  EXPECT_TRUE(mk::is_subnormal(smallest_normal * 0.5));
  {
    const mk::ScopedDenormalMode flush;
    EXPECT_EQ(mk::denormal_mode(), mk::kFlushDenormals);
    EXPECT_EQ(smallest_normal * 0.5, 0.0);  // FTZ
    {
      const mk::ScopedDenormalMode exact(0);
      EXPECT_EQ(mk::denormal_mode(), 0u);
      mk::clear_denormal_operand_flag();
      volatile double sub = smallest_normal * 0.5;
      volatile double sum = sub + 1.0;
      (void)sum;
      EXPECT_TRUE(mk::denormal_operand_seen());
    }
    EXPECT_EQ(mk::denormal_mode(), mk::kFlushDenormals);
    // The flag raised inside the inner guard outlives it (only FTZ/DAZ are restored).
    EXPECT_TRUE(mk::denormal_operand_seen());
    mk::clear_denormal_operand_flag();
    volatile double sub = std::bit_cast<double>(std::uint64_t{1});  // 4.9e-324
    volatile double sum = sub + 1.0;                                // DAZ: read as 0, no DE
    (void)sum;
    EXPECT_FALSE(mk::denormal_operand_seen());
  }
  EXPECT_EQ(mk::denormal_mode(), 0u);
}

TEST(DenormalMode, ParallelForWorkersRunInTheCallersMode) {
  for (unsigned mode : {mk::kFlushDenormals, 0u}) {
    const mk::ScopedDenormalMode caller(mode);
    std::vector<unsigned> seen(4, 99u);
    std::vector<double> half_min(4, -1.0);
    mk::ParallelFor(4, 1, 4, [&](std::size_t part, std::size_t begin, std::size_t end) {
      volatile double smallest_normal = DBL_MIN;
      for (std::size_t i = begin; i < end; ++i) {
        seen[i] = mk::denormal_mode();
        half_min[i] = smallest_normal * 0.5;
      }
      (void)part;
    });
    for (std::size_t i = 0; i < 4; ++i) {
      EXPECT_EQ(seen[i], mode) << "range entry " << i;
      EXPECT_EQ(half_min[i] == 0.0, mode != 0) << "range entry " << i;
    }
  }
}

// ---- The spectral model: the modal state after the laser is off ----------

struct Decayed {
  std::unique_ptr<ms::SpectralThermalModel> cut, exact;  // coefficient_cutoff default / 0
  std::size_t worst_cut = 0, worst_exact = 0;  // most subnormal modes seen at a checkpoint
  bool denormal_operand_cut = false;           // DE raised while stepping `cut`
};

// 1 s of 0.42 W at the centre (Tab. 3.1's power), then `dark` seconds off,
// dt = 10 ms (Tab. 4.6), Tab. 4.5 mesh and beam r_L = 1.02 mm.
Decayed decay(ms::ModalStep rule, double dark) {
  Decayed d;
  ms::SpectralOptions o;
  o.time_step = rule;
  std::string error;
  d.cut = ms::SpectralThermalModel::Create(kWater, ms::LaserBeam{1.02 * mm}, kTab45, o, &error);
  o.coefficient_cutoff = 0.0;
  d.exact = ms::SpectralThermalModel::Create(kWater, ms::LaserBeam{1.02 * mm}, kTab45, o, &error);
  EXPECT_TRUE(d.cut && d.exact) << error;
  for (int k = 0; k < 100; ++k) {
    d.cut->step(0.01, kCentre, kCentre, 0.42, 0.42);
    d.exact->step(0.01, kCentre, kCentre, 0.42, 0.42);
  }
  mk::clear_denormal_operand_flag();
  const long steps = std::lround(dark / 0.01);
  for (long k = 1; k <= steps; ++k) {
    d.cut->step(0.01, kCentre, kCentre, 0.0, 0.0);
    if (k % 250 == 0) d.worst_cut = std::max(d.worst_cut, mk::count_subnormal(d.cut->modes()));
  }
  d.denormal_operand_cut = mk::denormal_operand_seen();
  for (long k = 1; k <= steps; ++k) {
    d.exact->step(0.01, kCentre, kCentre, 0.0, 0.0);
    if (k % 250 == 0)
      d.worst_exact = std::max(d.worst_exact, mk::count_subnormal(d.exact->modes()));
  }
  return d;
}

class SpectralDecay : public ::testing::TestWithParam<ms::ModalStep> {};

// 80 s dark: without the cut-off more than half of the 2028 modes are
// subnormal (the first turn so after ~20 s: their decay factors per step are
// 0.68 to 0.9998); with it none is, no step reads one, and the field is the same.
TEST_P(SpectralDecay, NoModeTurnsSubnormalAndTheFieldIsUnchanged) {
  const Decayed d = decay(GetParam(), 80.0);
  std::printf("subnormal modes of %zu: %zu without the cut-off, %zu with it\n",
              d.exact->modes().size(), d.worst_exact, d.worst_cut);
  EXPECT_GT(d.worst_exact, d.exact->modes().size() / 2) << "the witness: without the cut-off";
  EXPECT_EQ(d.worst_cut, 0u);
  EXPECT_EQ(mk::count_subnormal(d.cut->modes()), 0u);
  EXPECT_FALSE(d.denormal_operand_cut);

  // Modes evolve independently: every kept mode is bit for bit the uncut
  // one, every zeroed one was below 2^-600 of the largest.
  const auto a = d.cut->modes(), b = d.exact->modes();
  const double largest = max_abs(b);
  std::size_t zeroed = 0;
  for (std::size_t m = 0; m < a.size(); ++m) {
    if (a[m] != 0.0) {
      EXPECT_EQ(a[m], b[m]) << "mode " << m;
    } else {
      ++zeroed;
      EXPECT_LT(std::abs(b[m]), 0x1p-600 * largest) << "mode " << m;
    }
  }
  EXPECT_GT(zeroed, 0u);
  // The field: nodes, temperature and gradient probes.
  const auto w = d.cut->nodal_field(), w_exact = d.exact->nodal_field();
  EXPECT_LT(worst_relative(w, w_exact), 1e-12);
  for (const Vec2& x : {Vec2(9 * mm, 6.5 * mm), Vec2(1 * mm, 1 * mm), Vec2(15.2 * mm, 11.3 * mm)}) {
    const double t = d.exact->temperature_at(x);
    EXPECT_NEAR(d.cut->temperature_at(x), t, 1e-12 * std::abs(t));
    const Vec2 g = d.exact->gradient_at(x);
    EXPECT_LE((d.cut->gradient_at(x) - g).norm(), 1e-12 * g.norm());
  }
}

INSTANTIATE_TEST_SUITE_P(CrankNicolsonAndExponential, SpectralDecay,
                         ::testing::Values(ms::ModalStep::kCrankNicolson,
                                           ms::ModalStep::kExponential));

// The MPC's forecast of the decayed state (Tab. 4.6: 1 s horizon at 30 ms,
// the laser on for the first step): its free and forced parts are cut as the
// state is. Building it and probing a batch reads no subnormal, and its
// predictions equal the uncut forecast's.
TEST(SpectralDecay, ForecastBuffersStayNormal) {
  const Decayed d = decay(ms::ModalStep::kCrankNicolson, 80.0);
  const ms::Horizon h{0.03, 33, {0.003}};
  const std::vector<Vec2> laser{kCentre, kCentre + Vec2(1 * mm, 0), Vec2(2 * mm, 10 * mm)};
  const std::vector<Vec2> droplet{kCentre + Vec2(1 * mm, 1 * mm), kCentre + Vec2(2 * mm, 0),
                                  Vec2(14 * mm, 1 * mm)};
  auto run = [&](const ms::SpectralThermalModel& m, std::vector<double>* w, std::vector<Vec2>* g) {
    mk::clear_denormal_operand_flag();
    auto forecast = m.forecast(h);
    auto batch = forecast->begin(laser);
    std::vector<double> wk(laser.size());
    std::vector<Vec2> gk(laser.size());
    for (int k = 1; k <= h.steps; ++k) {
      batch->at_step(k, droplet, gk, wk);
      w->insert(w->end(), wk.begin(), wk.end());
      g->insert(g->end(), gk.begin(), gk.end());
    }
    return mk::denormal_operand_seen();
  };
  std::vector<double> w_cut, w_exact;
  std::vector<Vec2> g_cut, g_exact;
  EXPECT_TRUE(run(*d.exact, &w_exact, &g_exact)) << "the witness: the uncut forecast";
  EXPECT_FALSE(run(*d.cut, &w_cut, &g_cut));
  EXPECT_LT(worst_relative(w_cut, w_exact), 1e-12);
  for (std::size_t i = 0; i < g_cut.size(); ++i)
    EXPECT_LE((g_cut[i] - g_exact[i]).norm(), 1e-12 * g_exact[i].norm());
}

// The MPC's predictor flushes even where the model does not cut: the uncut
// decayed state, prepared and evaluated through TrackingPredictor, reads no
// subnormal operand (the same forecast outside it does; see above).
TEST(SpectralDecay, TrackingPredictorRunsFlushed) {
  const Decayed d = decay(ms::ModalStep::kCrankNicolson, 80.0);
  namespace mpc = marangoni::mpc;
  mpc::ReferencePath path;
  std::string error;
  ASSERT_TRUE(mpc::ReferencePath::Create(
      std::vector<Vec2>{{2 * mm, 2.5 * mm}, {8 * mm, 2.5 * mm}, {12.5 * mm, 10.3 * mm}}, 1 * mm,
      &path, &error))
      << error;
  mpc::TrackingMpcOptions o;  // Tab. 4.6
  o.horizon = 1.0;
  o.step = 0.03;
  o.laser_on = 0.03;
  o.power = 0.003;
  o.threads = 1;  // DE is per thread: read it on this one
  mpc::TrackingPredictor predictor(path, ms::DropletParameters{}, kTab45, o);
  mpc::TrackingPredictor::Start start;
  start.droplet.position = {2.5 * mm, 2.8 * mm};
  start.xi = path.project(start.droplet.position);
  mk::clear_denormal_operand_flag();
  predictor.prepare(*d.exact, start);
  const std::vector<Vec2> lasers{{1.5 * mm, 2.6 * mm}, {3 * mm, 3 * mm}, {14 * mm, 11 * mm}};
  std::vector<double> cost(lasers.size());
  predictor.costs(lasers, {}, cost);
  (void)predictor.trajectory(lasers[0]);
  EXPECT_FALSE(mk::denormal_operand_seen());
  EXPECT_EQ(mk::denormal_mode(), 0u) << "the caller's mode is restored";
}

// ---- The FE model: the implicit solve's front far from the spot ------------

// A 60 x 3 mm strip at 0.1 mm with the spot 1.5 mm from one end: the CN
// solve's response decays by ~0.27 per node (the consistent mass matrix's
// 2 - sqrt 3), so 550 nodes away the first steps' values are below 2^-1022.
// Seen on the 45 mm square at 0.1 mm as well (11146 subnormal nodes after
// one step of a spot 2 mm from a corner).
std::unique_ptr<ms::FeThermalModel> strip() {
  ms::FeOptions o;
  o.element_size = 0.1 * mm;
  std::string error;
  auto m = ms::FeThermalModel::Create(kWater, ms::LaserBeam{1.02 * mm}, {{0, 0}, {60 * mm, 3 * mm}},
                                      o, &error);
  EXPECT_TRUE(m) << error;
  return m;
}

TEST(FeFront, PlantSteppingFlushesTheStateAndKeepsTheField) {
  const Vec2 spot(1.5 * mm, 1.5 * mm);
  auto bare = strip();
  ms::PlantOptions po;  // dt = 10 ms, laser placed instantly
  ms::PlantState initial;
  initial.gantry.position = spot;
  initial.laser_power = 0.42;
  initial.droplet.position = {5 * mm, 1.5 * mm};
  ms::Plant plant(po, ms::GantryParameters{}, ms::DropletParameters{}, strip(), initial);
  const auto& flushed = dynamic_cast<const ms::FeThermalModel&>(plant.thermal());
  std::size_t bare_subnormal = 0;
  for (int k = 1; k <= 5; ++k) {
    bare->step(0.01, spot, spot, 0.42, 0.42);
    bare_subnormal = std::max(bare_subnormal, mk::count_subnormal(bare->state()));
    plant.step({spot, 0.42});
    EXPECT_EQ(mk::count_subnormal(flushed.state()), 0u) << "step " << k;
  }
  std::printf("FE strip: %zu of %zu nodes subnormal without FTZ/DAZ\n", bare_subnormal,
              bare->state().size());
  EXPECT_GT(bare_subnormal, 0u) << "the witness: the bare FE step";
  EXPECT_EQ(mk::denormal_mode(), 0u) << "the caller's mode is restored";
  // Flushing perturbs the solve by multiples of 2^-1022 only, which the
  // triangular solves carry into the values just above: measured, 1e-12
  // relative from 2^-978 up, at most 2^-1004 absolute. Hence: to 1e-12
  // relative or 2^-990 ~ 1e-298 K absolute.
  const auto a = flushed.state(), b = bare->state();
  std::size_t disagree = 0;
  for (std::size_t i = 0; i < b.size(); ++i)
    disagree += !(std::abs(a[i] - b[i]) <= 1e-12 * std::abs(b[i]) + 0x1p-990);
  EXPECT_EQ(disagree, 0u);
  EXPECT_GT(max_abs(b), 0.1) << "a heated strip (K)";
}

// The FE forecast (the free trajectory, and the candidates' responses from
// rest to their own loads, one multi-RHS solve per step) under the predictor.
TEST(FeFront, TrackingPredictorRunsFlushed) {
  namespace mpc = marangoni::mpc;
  auto model = strip();
  for (int k = 0; k < 3; ++k)
    model->step(0.01, {1.5 * mm, 1.5 * mm}, {1.5 * mm, 1.5 * mm}, 0.42, 0.42);
  mpc::ReferencePath path;
  std::string error;
  ASSERT_TRUE(mpc::ReferencePath::Create(std::vector<Vec2>{{3 * mm, 1.5 * mm}, {20 * mm, 1.5 * mm}},
                                         1 * mm, &path, &error))
      << error;
  mpc::TrackingMpcOptions o;
  o.horizon = 0.09;
  o.step = 0.03;
  o.laser_on = 0.03;
  o.power = 0.42;
  o.threads = 1;
  const ms::Box domain{{0, 0}, {60 * mm, 3 * mm}};
  mpc::TrackingPredictor predictor(path, ms::DropletParameters{}, domain, o);
  mpc::TrackingPredictor::Start start;
  start.droplet.position = {3 * mm, 1.5 * mm};
  start.xi = path.project(start.droplet.position);
  const std::vector<Vec2> lasers{{2 * mm, 1.5 * mm}, {2.5 * mm, 1.0 * mm}};
  // The witness: the same forecast outside the predictor.
  {
    mk::clear_denormal_operand_flag();
    auto forecast = model->forecast(predictor.horizon());
    auto batch = forecast->begin(lasers);
    std::vector<Vec2> g(2);
    std::vector<double> w(2);
    batch->at_step(1, std::vector<Vec2>(2, start.droplet.position), g, w);
    EXPECT_TRUE(mk::denormal_operand_seen()) << "the witness: the bare FE forecast";
  }
  mk::clear_denormal_operand_flag();
  predictor.prepare(*model, start);
  std::vector<double> cost(lasers.size());
  predictor.costs(lasers, {}, cost);
  EXPECT_FALSE(mk::denormal_operand_seen());
}

// ---- The pulse sum: weak pulses far from the probe --------------------------

// 6 s of a 3 mW point source (the §4.5 MPC's power) moving 1 mm/s along x,
// then dark: the probe 30 mm ahead sees each pulse at 2 r^2 / s > 700 for
// its first seconds, where the vector kernels clamp the exp at e^-700 ~ 1e-304;
// times an amplitude below 2.4e-4 K that term used to be subnormal.
ms::PulseSumModel weak_history(double radius) {
  ms::PulseSumModel m(kWater, ms::LaserBeam{radius});
  Vec2 x = kCentre;
  for (int k = 0; k < 600; ++k) {
    const Vec2 next = x + Vec2(0.01 * mm, 0);
    m.step(0.01, x, next, 0.003, 0.003);
    x = next;
  }
  for (int k = 0; k < 100; ++k) m.step(0.01, x, x, 0.0, 0.0);
  return m;
}

// The sum in long double (15-bit exponent: nothing is subnormal there), and
// the count of terms the old double formula amplitude * exp(max(arg, -700)) made subnormal.
mk::FieldSample long_double_sum(const ms::PulseSumModel& m, double qx, double qy,
                                std::size_t* old_subnormal_terms) {
  const auto p = m.pulses();
  const auto& c = m.constants();
  long double w = 0, gx = 0, gy = 0;
  *old_subnormal_terms = 0;
  for (std::size_t j = 0; j < p.size(); ++j) {
    const double age = m.time() - p.time[j];
    if (!(age > 0.0)) continue;
    const double s = 8.0 * c.diffusivity * age + c.beam_radius_squared;
    const double dx = qx - p.x[j], dy = qy - p.y[j];
    const double amplitude = 0.6366197723675814 * c.absorption * p.energy[j] / c.heat_capacity / s;
    const double arg = -2.0 * (dx * dx + dy * dy) / s;
    *old_subnormal_terms += mk::is_subnormal(amplitude * std::exp(std::max(arg, -700.0)));
    const long double e = (long double)amplitude * std::exp((long double)arg);
    w += e;
    gx += -4.0L * e / s * dx;
    gy += -4.0L * e / s * dy;
  }
  return {double(w), double(gx), double(gy)};
}

TEST(PulseSumFar, DirectKernelsReadNoSubnormalAtAnyIsa) {
  const auto m = weak_history(0.0);
  const double qx = kCentre.x() + 36 * mm, qy = kCentre.y();
  std::size_t old_terms = 0;
  const auto ref = long_double_sum(m, qx, qy, &old_terms);
  std::printf("%zu of %zu terms subnormal by the old formula\n", old_terms, m.pulse_count());
  EXPECT_GT(old_terms, 0u) << "the witness";
  for (mk::Isa isa : mk::available_isas()) {
    SCOPED_TRACE(mk::isa_name(isa));
    for (mk::ExpKind exp : {mk::ExpKind::kLibmvec, mk::ExpKind::kXsimd}) {
      double w = 0, gx = 0, gy = 0;
      mk::clear_denormal_operand_flag();
      mk::pulse_sum_direct(m.pulses(), m.constants(), m.time(), {&qx, 1}, {&qy, 1},
                           {{&w, 1}, {&gx, 1}, {&gy, 1}}, {isa, exp, 1});
      EXPECT_FALSE(mk::denormal_operand_seen());
      EXPECT_NEAR(w, ref.temperature, 1e-12 * std::abs(ref.temperature));
      EXPECT_NEAR(gx, ref.gradient_x, 1e-12 * std::abs(ref.gradient_x));
    }
  }
}

// The forecast: the free history through the prepared kernel, the
// candidates' own pulses through pulse_field, for a far droplet.
TEST(PulseSumFar, ForecastReadsNoSubnormal) {
  for (double radius : {0.0, 1.02 * mm}) {
    SCOPED_TRACE(radius);
    const auto m = weak_history(radius);
    const ms::Horizon h{0.03, 33, {0.003}};
    const Vec2 last(kCentre.x() + 6 * mm, kCentre.y());
    const std::vector<Vec2> laser{last, last + Vec2(1 * mm, 0)};
    const std::vector<Vec2> droplet{last + Vec2(1 * mm, 1 * mm), last + Vec2(25 * mm, 0)};
    mk::clear_denormal_operand_flag();
    auto forecast = m.forecast(h);
    auto batch = forecast->begin(laser);
    std::vector<Vec2> g(2);
    std::vector<double> w(2);
    for (int k = 1; k <= h.steps; ++k) batch->at_step(k, droplet, g, w);
    EXPECT_FALSE(mk::denormal_operand_seen());
  }
}

}  // namespace

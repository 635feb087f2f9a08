// The SIMD pulse sums equal the scalar reference on fresh random inputs, for
// every ISA this machine can run (each forced in turn) and both vector exps.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "marangoni/kernels/pulse_simd.h"

namespace mk = marangoni::kernels;

namespace {

struct Inputs {
  std::vector<double> x, y, e, t, qx, qy;
  mk::PulseConstants c{1.4377e-7, 997.0 * 4186.0, 70.7, 0.0};
  mk::PulseView view() const { return {x, y, e, t}; }
};

// n pulses along a random walk (some in the future, some dark), k queries.
Inputs random_inputs(std::uint64_t seed, std::size_t n, std::size_t k, double beam_radius) {
  Inputs in;
  in.c.beam_radius_squared = beam_radius * beam_radius;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> step(0.0, 2e-5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double x = 0, y = 0;
  for (std::size_t j = 0; j < n; ++j) {
    x += step(rng);
    y += step(rng);
    in.x.push_back(x);
    in.y.push_back(y);
    in.e.push_back(u(rng) < 0.05 ? 0.0 : 0.42 * 0.01 * u(rng));
    in.t.push_back(0.01 * double(j) + (u(rng) < 0.02 ? 100.0 : 0.0));  // 2% not yet emitted
  }
  for (std::size_t i = 0; i < k; ++i) {
    in.qx.push_back(x + 6e-3 * (u(rng) - 0.5));
    in.qy.push_back(y + 6e-3 * (u(rng) - 0.5));
  }
  return in;
}

// The scale against which rounding is judged: the sum of |terms|.
mk::FieldSample absolute_sum(const Inputs& in, double t, double qx, double qy) {
  mk::FieldSample s;
  for (std::size_t j = 0; j < in.x.size(); ++j) {
    const auto f = mk::pulse_field(in.c, in.e[j], t - in.t[j], qx - in.x[j], qy - in.y[j]);
    s.temperature += std::abs(f.temperature);
    s.gradient_x += std::abs(f.gradient_x);
    s.gradient_y += std::abs(f.gradient_y);
  }
  return s;
}

struct Variant {
  mk::Isa isa;
  mk::ExpKind exp;
};

std::vector<Variant> variants() {
  std::vector<Variant> out;
  for (mk::Isa isa : mk::available_isas())
    for (mk::ExpKind e : {mk::ExpKind::kLibmvec, mk::ExpKind::kXsimd}) out.push_back({isa, e});
  return out;
}

std::string name_of(const Variant& v) {
  std::string n = mk::isa_name(v.isa);
  for (char& ch : n)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  return n + (v.exp == mk::ExpKind::kLibmvec ? "_libmvec" : "_xsimd");
}

class SimdKernels : public ::testing::TestWithParam<Variant> {};

void expect_close(const Inputs& in, double t, std::span<const double> w, std::span<const double> gx,
                  std::span<const double> gy, const char* what) {
  for (std::size_t i = 0; i < in.qx.size(); ++i) {
    const auto ref = mk::pulse_sum_naive(in.view(), in.c, t, in.qx[i], in.qy[i]);
    const auto scale = absolute_sum(in, t, in.qx[i], in.qy[i]);
    EXPECT_LE(std::abs(w[i] - ref.temperature), 1e-12 * scale.temperature) << what << " query " << i;
    EXPECT_LE(std::abs(gx[i] - ref.gradient_x), 1e-12 * scale.gradient_x) << what << " query " << i;
    EXPECT_LE(std::abs(gy[i] - ref.gradient_y), 1e-12 * scale.gradient_y) << what << " query " << i;
  }
}

TEST_P(SimdKernels, DirectAndPreparedEqualTheNaiveSum) {
  const Variant v = GetParam();
  ASSERT_TRUE(mk::isa_available(v.isa));
  for (double rl : {0.0, 0.25e-3, 1.02e-3}) {
    for (std::uint64_t seed : {11u, 12u}) {
      const Inputs in = random_inputs(seed + std::uint64_t(rl * 1e6), 1237, 37, rl);
      const double t = 12.37 + 0.003;
      std::vector<double> w(37), gx(37), gy(37);
      mk::KernelOptions options{v.isa, v.exp, 1};
      mk::pulse_sum_direct(in.view(), in.c, t, in.qx, in.qy, {w, gx, gy}, options);
      expect_close(in, t, w, gx, gy, "direct");
      mk::PreparedPulses prepared;
      mk::prepare_pulses(in.view(), in.c, t, &prepared, options);
      std::fill(w.begin(), w.end(), -1.0);
      mk::pulse_sum_prepared(prepared, in.qx, in.qy, {w, gx, gy}, options);
      expect_close(in, t, w, gx, gy, "prepared");
      // The prepared scalar twin agrees too.
      std::vector<double> nw(37), ngx(37), ngy(37);
      mk::pulse_sum_prepared_naive(prepared, in.qx, in.qy, {nw, ngx, ngy});
      expect_close(in, t, nw, ngx, ngy, "prepared naive");
    }
  }
}

TEST_P(SimdKernels, TwoThreadsGiveTheSameResult) {
  const Variant v = GetParam();
  const Inputs in = random_inputs(21, 5000, 300, 0.5e-3);
  const double t = 51.0;
  std::vector<double> w1(300), gx1(300), gy1(300), w2(300), gx2(300), gy2(300);
  mk::PreparedPulses prepared;
  mk::prepare_pulses(in.view(), in.c, t, &prepared, {v.isa, v.exp, 1});
  mk::pulse_sum_prepared(prepared, in.qx, in.qy, {w1, gx1, gy1}, {v.isa, v.exp, 1});
  mk::pulse_sum_prepared(prepared, in.qx, in.qy, {w2, gx2, gy2}, {v.isa, v.exp, 2});
  EXPECT_EQ(w1, w2);  // queries are independent: bit for bit
  EXPECT_EQ(gx1, gx2);
  mk::pulse_sum_direct(in.view(), in.c, t, std::span(in.qx).first(5), std::span(in.qy).first(5),
                       {w1, gx1, gy1}, {v.isa, v.exp, 1});
  mk::pulse_sum_direct(in.view(), in.c, t, std::span(in.qx).first(5), std::span(in.qy).first(5),
                       {w2, gx2, gy2}, {v.isa, v.exp, 2});
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(w1[std::size_t(i)], w2[std::size_t(i)], 1e-13 * std::abs(w1[std::size_t(i)]));
}

TEST_P(SimdKernels, FarQueriesUnderflowToZeroWithoutNaN) {
  const Variant v = GetParam();
  Inputs in = random_inputs(31, 100, 20, 0.1e-3);
  for (double& q : in.qx) q += 1.0;  // a metre away: every exp underflows
  std::vector<double> w(20), gx(20), gy(20);
  mk::pulse_sum_direct(in.view(), in.c, 1.5, in.qx, in.qy, {w, gx, gy}, {v.isa, v.exp, 1});
  for (double x : w) EXPECT_LT(x, 1e-290);  // the exp floor: exp(-700) times an amplitude
  mk::PreparedPulses prepared;
  mk::prepare_pulses(in.view(), in.c, 1.5, &prepared, {v.isa, v.exp, 1});
  mk::pulse_sum_prepared(prepared, in.qx, in.qy, {w, gx, gy}, {v.isa, v.exp, 1});
  for (std::size_t i = 0; i < 20; ++i) {
    EXPECT_FALSE(std::isnan(w[i]) || std::isnan(gx[i]));
    EXPECT_LT(w[i], 1e-290);
  }
}

INSTANTIATE_TEST_SUITE_P(Isas, SimdKernels, ::testing::ValuesIn(variants()),
                         [](const auto& param_info) { return name_of(param_info.param); });

TEST(SimdKernels, ThisMachineRunsEveryCompiledIsa) {
  // The dispatcher picks the best ISA; all lower ones must run too (they are
  // what a machine without AVX-512 gets).
  EXPECT_TRUE(mk::isa_available(mk::Isa::kScalar));
  EXPECT_TRUE(mk::isa_available(mk::best_isa()));
  std::printf("best ISA here: %s\n", mk::isa_name(mk::best_isa()));
}

}  // namespace

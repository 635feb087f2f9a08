#include "marangoni/kernels/pulse_simd.h"

#include <xsimd/config/xsimd_cpuid.hpp>

#include <cassert>
#include <cmath>
#include <numbers>

#include "internal/kernel_table.h"
#include "marangoni/config.h"
#include "marangoni/kernels/parallel_for.h"

#if MARANGONI_WITH_OPENMP
#include <omp.h>
#endif

namespace marangoni::kernels {
namespace {

const internal::KernelTable* table_of(Isa isa) {
  switch (isa) {
    case Isa::kSse42: return &internal::sse42_table();
    case Isa::kAvx2: return &internal::avx2_table();
    case Isa::kAvx512: return &internal::avx512_table();
    case Isa::kScalar: return nullptr;
  }
  return nullptr;
}

int exp_index(ExpKind e) { return e == ExpKind::kLibmvec ? 0 : 1; }

// Falls back to the best ISA this CPU runs when asked for one it cannot.
Isa usable(Isa isa) { return isa_available(isa) ? isa : best_isa(); }

}  // namespace

int max_threads() {
#if MARANGONI_WITH_OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::kScalar: return "scalar";
    case Isa::kSse42: return "sse4.2";
    case Isa::kAvx2: return "avx2+fma";
    case Isa::kAvx512: return "avx512f";
  }
  return "?";
}

bool isa_available(Isa isa) {
  static const auto cpu = xsimd::available_architectures();
  switch (isa) {
    case Isa::kScalar: return true;
    case Isa::kSse42: return cpu.sse4_2;
    case Isa::kAvx2: return cpu.avx2 && cpu.fma3_avx2;
    case Isa::kAvx512: return cpu.avx512f;
  }
  return false;
}

Isa best_isa() {
  for (Isa isa : {Isa::kAvx512, Isa::kAvx2, Isa::kSse42})
    if (isa_available(isa)) return isa;
  return Isa::kScalar;
}

std::vector<Isa> available_isas() {
  std::vector<Isa> out;
  for (Isa isa : {Isa::kScalar, Isa::kSse42, Isa::kAvx2, Isa::kAvx512})
    if (isa_available(isa)) out.push_back(isa);
  return out;
}

void prepare_pulses(const PulseView& p, const PulseConstants& c, double t, PreparedPulses* out,
                    const KernelOptions& options) {
  const double scale = (2.0 / std::numbers::pi) * c.absorption / c.heat_capacity;
  out->time = t;
  out->x.clear();
  out->y.clear();
  out->m.clear();
  out->l.clear();
  for (std::size_t j = 0; j < p.size(); ++j) {
    const double age = t - p.time[j];
    if (!(age > 0.0) || p.energy[j] == 0.0) continue;  // erratum 3
    const double inv_s = 1.0 / (8.0 * c.diffusivity * age + c.beam_radius_squared);
    out->x.push_back(p.x[j]);
    out->y.push_back(p.y[j]);
    out->m.push_back(-2.0 * inv_s);
    out->l.push_back(scale * p.energy[j] * inv_s);  // the log is taken below, vectorised
  }
  const Isa isa = usable(options.isa);
  if (isa == Isa::kScalar) {
    for (double& v : out->l) v = std::log(v);
  } else {
    table_of(isa)->log[exp_index(options.exp)](out->l.data(), out->l.size());
  }
}

void pulse_sum_direct(const PulseView& p, const PulseConstants& c, double t,
                      std::span<const double> qx, std::span<const double> qy, FieldOut out,
                      const KernelOptions& options) {
  assert(qx.size() == qy.size() && out.temperature.size() >= qx.size());
  const Isa isa = usable(options.isa);
  if (isa == Isa::kScalar) {
    for (std::size_t i = 0; i < qx.size(); ++i) {
      const FieldSample f = pulse_sum_naive(p, c, t, qx[i], qy[i]);
      out.temperature[i] = f.temperature;
      out.gradient_x[i] = f.gradient_x;
      out.gradient_y[i] = f.gradient_y;
    }
    return;
  }
  const auto direct = table_of(isa)->direct[exp_index(options.exp)];
  const internal::KernelTable::Pulses raw{p.x.data(), p.y.data(), p.energy.data(), p.time.data()};
  const int threads = std::max(1, options.threads);
  // Threads split the pulses of each query; partial sums are added in a fixed
  // order, so the result does not depend on scheduling.
  constexpr std::size_t kGrain = 1024;
  std::vector<double> partial(3 * std::size_t(threads));
  for (std::size_t i = 0; i < qx.size(); ++i) {
    std::fill(partial.begin(), partial.end(), 0.0);
    ParallelFor(p.size(), kGrain, threads, [&](std::size_t part, std::size_t b, std::size_t e) {
      direct(raw, c, t, qx[i], qy[i], b, e, &partial[3 * part], &partial[3 * part + 1],
             &partial[3 * part + 2]);
    });
    double w = 0.0, gx = 0.0, gy = 0.0;
    for (int k = 0; k < threads; ++k) {
      w += partial[3 * std::size_t(k)];
      gx += partial[3 * std::size_t(k) + 1];
      gy += partial[3 * std::size_t(k) + 2];
    }
    out.temperature[i] = w;
    out.gradient_x[i] = gx;
    out.gradient_y[i] = gy;
  }
}

void pulse_sum_prepared(const PreparedPulses& p, std::span<const double> qx,
                        std::span<const double> qy, FieldOut out, const KernelOptions& options) {
  assert(qx.size() == qy.size() && out.temperature.size() >= qx.size());
  const Isa isa = usable(options.isa);
  if (isa == Isa::kScalar) {
    pulse_sum_prepared_naive(p, qx, qy, out);
    return;
  }
  const internal::KernelTable& table = *table_of(isa);
  const auto prepared = table.prepared[exp_index(options.exp)];
  const internal::KernelTable::Prepared4 raw{p.x.data(), p.y.data(), p.m.data(), p.l.data(),
                                             p.size()};
  // Threads over blocks of queries (two SIMD registers per block).
  ParallelFor(qx.size(), 2 * table.lanes, std::max(1, options.threads),
              [&](std::size_t, std::size_t b, std::size_t e) {
                prepared(raw, qx.data(), qy.data(), b, e, out.temperature.data(),
                         out.gradient_x.data(), out.gradient_y.data());
              });
}

void pulse_sum_prepared_naive(const PreparedPulses& p, std::span<const double> qx,
                              std::span<const double> qy, FieldOut out) {
  for (std::size_t i = 0; i < qx.size(); ++i) {
    double w = 0.0, gx = 0.0, gy = 0.0;
    for (std::size_t j = 0; j < p.size(); ++j) {
      const double dx = qx[i] - p.x[j], dy = qy[i] - p.y[j];
      const double e = std::exp(p.l[j] + p.m[j] * (dx * dx + dy * dy));
      w += e;
      gx += 2.0 * p.m[j] * e * dx;
      gy += 2.0 * p.m[j] * e * dy;
    }
    out.temperature[i] = w;
    out.gradient_x[i] = gx;
    out.gradient_y[i] = gy;
  }
}

}  // namespace marangoni::kernels

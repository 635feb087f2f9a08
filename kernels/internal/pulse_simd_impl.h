// The SIMD pulse-sum kernels as templates over the xsimd architecture. Each
// pulse_simd_<isa>.cc includes this with its own compiler flags and exports a
// KernelTable; everything here has internal linkage so that no code compiled
// for one ISA can be picked by the linker for another.
#pragma once

#include <immintrin.h>

#include <xsimd/xsimd.hpp>

#include "kernel_table.h"
#include "marangoni/kernels/pulse_simd.h"

extern "C" {
__m128d _ZGVbN2v_exp(__m128d);
__m128d _ZGVbN2v_log(__m128d);
#if defined(__AVX2__)
__m256d _ZGVdN4v_exp(__m256d);
__m256d _ZGVdN4v_log(__m256d);
#endif
#if defined(__AVX512F__)
__m512d _ZGVeN8v_exp(__m512d);
__m512d _ZGVeN8v_log(__m512d);
#endif
}

namespace marangoni::kernels::internal {
namespace {

template <class Arch>
struct Libmvec;
template <>
struct Libmvec<xsimd::sse4_2> {
  static __m128d exp(__m128d x) { return _ZGVbN2v_exp(x); }
  static __m128d log(__m128d x) { return _ZGVbN2v_log(x); }
};
#if defined(__AVX2__)
template <>
struct Libmvec<xsimd::fma3<xsimd::avx2>> {
  static __m256d exp(__m256d x) { return _ZGVdN4v_exp(x); }
  static __m256d log(__m256d x) { return _ZGVdN4v_log(x); }
};
#endif
#if defined(__AVX512F__)
template <>
struct Libmvec<xsimd::avx512f> {
  static __m512d exp(__m512d x) { return _ZGVeN8v_exp(x); }
  static __m512d log(__m512d x) { return _ZGVeN8v_log(x); }
};
#endif

template <class Arch, ExpKind kExp>
inline xsimd::batch<double, Arch> vexp(xsimd::batch<double, Arch> x) {
  if constexpr (kExp == ExpKind::kLibmvec) {
    return Libmvec<Arch>::exp(x);
  } else {
    return xsimd::exp(x);
  }
}
template <class Arch, ExpKind kExp>
inline xsimd::batch<double, Arch> vlog(xsimd::batch<double, Arch> x) {
  if constexpr (kExp == ExpKind::kLibmvec) {
    return Libmvec<Arch>::log(x);
  } else {
    return xsimd::log(x);
  }
}

// exp(-700) ~ 1e-304: clamping keeps every argument in the fast, normal range
// of the vector exp; the terms it changes are below 1e-300 of the amplitude.
constexpr double kExpFloor = -700.0;

// The direct kernel sums its terms in units of 2^-512 K: the amplitude
// (2/pi) beta E / (rho c_p s) times 2^512, the sums times 2^-512 at the end.
// Scaling by a power of two is exact, so the result is bit for bit the
// unscaled sum, but a term amplitude * exp(arg) >= amplitude * e^-700 stays
// normal down to amplitudes of 2^-524 ~ 2e-158 K instead of 2^-12 ~ 2.4e-4 K:
// without it a weak (3 mW) pulse far from the probe made every one of its
// terms subnormal (issue 11). Amplitudes stay below 2^512 ~ 1e154 K.
constexpr double kDirectScale = 0x1p512;
constexpr double kDirectUnscale = 0x1p-512;

// One query point against pulses [begin, end): lanes over pulses, division per term.
template <class Arch, ExpKind kExp>
void direct_range(KernelTable::Pulses p, PulseConstants c, double t, double qx, double qy,
                  std::size_t begin, std::size_t end, double* w, double* gx, double* gy) {
  using B = xsimd::batch<double, Arch>;
  constexpr std::size_t L = B::size;
  const B eight_alpha(8.0 * c.diffusivity), rl2(c.beam_radius_squared), tb(t), zero(0.0),
      floor(kExpFloor), two(2.0), bx(qx), by(qy);
  // 2^512 (2/pi) beta / (rho c_p), K m^2 / J: times E / s, the scaled amplitude.
  const B scale(kDirectScale * 0.6366197723675814 * c.absorption / c.heat_capacity);
  B sw(0.0), sgx(0.0), sgy(0.0);
  std::size_t j = begin;
  for (; j + L <= end; j += L) {
    const B age = tb - B::load_unaligned(p.time + j);
    const auto alive = age > zero;
    const B s = xsimd::fma(eight_alpha, age, rl2);
    const B inv = B(1.0) / s;
    const B dx = bx - B::load_unaligned(p.x + j);
    const B dy = by - B::load_unaligned(p.y + j);
    const B r2 = xsimd::fma(dx, dx, dy * dy);
    const B arg = xsimd::max(-two * r2 * inv, floor);
    const B e = xsimd::select(alive, scale * B::load_unaligned(p.energy + j) * inv *
                                         vexp<Arch, kExp>(arg), zero);
    sw += e;
    const B f = e * inv;
    sgx = xsimd::fma(f, dx, sgx);
    sgy = xsimd::fma(f, dy, sgy);
  }
  double tw = kDirectUnscale * xsimd::hadd(sw), tgx = -4.0 * kDirectUnscale * xsimd::hadd(sgx),
         tgy = -4.0 * kDirectUnscale * xsimd::hadd(sgy);
  for (; j < end; ++j) {
    const FieldSample f = pulse_field(c, p.energy[j], t - p.time[j], qx - p.x[j], qy - p.y[j]);
    tw += f.temperature;
    tgx += f.gradient_x;
    tgy += f.gradient_y;
  }
  *w = tw;
  *gx = tgx;
  *gy = tgy;
}

// Queries [qbegin, qend) (a multiple of L long, except at the very end)
// against all prepared pulses: lanes over queries, one broadcast pulse.
template <class Arch, ExpKind kExp>
void prepared_range(KernelTable::Prepared4 p, const double* qx, const double* qy,
                    std::size_t qbegin, std::size_t qend, double* w, double* gx, double* gy) {
  using B = xsimd::batch<double, Arch>;
  constexpr std::size_t L = B::size;
  const B floor(kExpFloor), two(2.0);
  const std::size_t n = p.n;
  const double* px = p.x;
  const double* py = p.y;
  const double* pm = p.m;
  const double* pl = p.l;
  std::size_t q = qbegin;
  // Two blocks at a time: two independent exp chains hide the exp's latency.
  for (; q + 2 * L <= qend; q += 2 * L) {
    const B ax = B::load_unaligned(qx + q), ay = B::load_unaligned(qy + q);
    const B bx = B::load_unaligned(qx + q + L), by = B::load_unaligned(qy + q + L);
    B aw(0.0), agx(0.0), agy(0.0), bw(0.0), bgx(0.0), bgy(0.0);
    for (std::size_t j = 0; j < n; ++j) {
      const B xj(px[j]), yj(py[j]), mj(pm[j]), lj(pl[j]);
      const B adx = ax - xj, ady = ay - yj, bdx = bx - xj, bdy = by - yj;
      const B ar2 = xsimd::fma(adx, adx, ady * ady), br2 = xsimd::fma(bdx, bdx, bdy * bdy);
      const B ae = vexp<Arch, kExp>(xsimd::max(xsimd::fma(mj, ar2, lj), floor));
      const B be = vexp<Arch, kExp>(xsimd::max(xsimd::fma(mj, br2, lj), floor));
      aw += ae;
      bw += be;
      const B af = ae * mj, bf = be * mj;
      agx = xsimd::fma(af, adx, agx);
      agy = xsimd::fma(af, ady, agy);
      bgx = xsimd::fma(bf, bdx, bgx);
      bgy = xsimd::fma(bf, bdy, bgy);
    }
    aw.store_unaligned(w + q);
    (two * agx).store_unaligned(gx + q);
    (two * agy).store_unaligned(gy + q);
    bw.store_unaligned(w + q + L);
    (two * bgx).store_unaligned(gx + q + L);
    (two * bgy).store_unaligned(gy + q + L);
  }
  // The rest, one (padded) block at a time.
  for (; q < qend; q += L) {
    const std::size_t valid = qend - q < L ? qend - q : L;
    alignas(64) double lx[L], ly[L], lw[L], lgx[L], lgy[L];
    for (std::size_t i = 0; i < L; ++i) {
      lx[i] = qx[q + (i < valid ? i : valid - 1)];
      ly[i] = qy[q + (i < valid ? i : valid - 1)];
    }
    const B ax = B::load_aligned(lx), ay = B::load_aligned(ly);
    B aw(0.0), agx(0.0), agy(0.0);
    for (std::size_t j = 0; j < n; ++j) {
      const B mj(pm[j]);
      const B adx = ax - B(px[j]), ady = ay - B(py[j]);
      const B ar2 = xsimd::fma(adx, adx, ady * ady);
      const B ae = vexp<Arch, kExp>(xsimd::max(xsimd::fma(mj, ar2, B(pl[j])), floor));
      aw += ae;
      const B af = ae * mj;
      agx = xsimd::fma(af, adx, agx);
      agy = xsimd::fma(af, ady, agy);
    }
    aw.store_aligned(lw);
    (two * agx).store_aligned(lgx);
    (two * agy).store_aligned(lgy);
    for (std::size_t i = 0; i < valid; ++i) {
      w[q + i] = lw[i];
      gx[q + i] = lgx[i];
      gy[q + i] = lgy[i];
    }
  }
}

// l_j = log(amplitude_j) in place, vectorised.
template <class Arch, ExpKind kExp>
void log_in_place(double* v, std::size_t n) {
  using B = xsimd::batch<double, Arch>;
  constexpr std::size_t L = B::size;
  std::size_t j = 0;
  for (; j + L <= n; j += L) vlog<Arch, kExp>(B::load_unaligned(v + j)).store_unaligned(v + j);
  for (; j < n; ++j) v[j] = __builtin_log(v[j]);
}

template <class Arch>
KernelTable make_table() {
  KernelTable t;
  t.direct[0] = &direct_range<Arch, ExpKind::kLibmvec>;
  t.direct[1] = &direct_range<Arch, ExpKind::kXsimd>;
  t.prepared[0] = &prepared_range<Arch, ExpKind::kLibmvec>;
  t.prepared[1] = &prepared_range<Arch, ExpKind::kXsimd>;
  t.log[0] = &log_in_place<Arch, ExpKind::kLibmvec>;
  t.log[1] = &log_in_place<Arch, ExpKind::kXsimd>;
  t.lanes = xsimd::batch<double, Arch>::size;
  return t;
}

}  // namespace
}  // namespace marangoni::kernels::internal

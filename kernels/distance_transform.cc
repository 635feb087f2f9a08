#include "marangoni/kernels/distance_transform.h"

#include <algorithm>
#include <stdexcept>
#include <vector>

namespace marangoni::kernels {

namespace {

// Beyond any squared distance on a lattice of up to 2^24 nodes a side, and
// finite (the envelope's intersections subtract these values).
constexpr double kFar = 1e30;

// d[q] = min_p (q - p)^2 + f[p] over the n samples f (f[p * stride]; d contiguous),
// by the lower envelope of the parabolas rooted at (p, f[p]).
void envelope_1d(const double* f, std::size_t stride, int n, double* d, std::vector<int>& v,
                 std::vector<double>& z) {
  v.resize(std::size_t(n));
  z.resize(std::size_t(n) + 1);
  int k = 0;
  v[0] = 0;
  z[0] = -kFar;
  z[1] = kFar;
  auto at = [&](int p) { return f[std::size_t(p) * stride]; };
  // Where the parabolas of q and p meet; z[0] = -kFar lies below every such
  // point (|s| <= kFar / 2 + n), so the search stops at k = 0.
  auto meet = [&](int q, int p) {
    return ((at(q) + double(q) * double(q)) - (at(p) + double(p) * double(p))) / (2.0 * double(q - p));
  };
  for (int q = 1; q < n; ++q) {
    double s = meet(q, v[std::size_t(k)]);
    while (s <= z[std::size_t(k)]) {
      --k;
      s = meet(q, v[std::size_t(k)]);
    }
    ++k;
    v[std::size_t(k)] = q;
    z[std::size_t(k)] = s;
    z[std::size_t(k) + 1] = kFar;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[std::size_t(k) + 1] < double(q)) ++k;
    const int p = v[std::size_t(k)];
    d[q] = double(q - p) * double(q - p) + at(p);
  }
}

void check(std::span<const char> seed, int nx, int ny, std::span<double> out) {
  if (nx < 0 || ny < 0 || seed.size() != std::size_t(nx) * std::size_t(ny) || out.size() != seed.size())
    throw std::invalid_argument("squared_distance_transform: seed and out must hold nx * ny values");
}

}  // namespace

void squared_distance_transform(std::span<const char> seed, int nx, int ny, std::span<double> out) {
  check(seed, nx, ny, out);
  if (nx == 0 || ny == 0) return;
  const auto w = std::size_t(nx);
  std::vector<double> f(seed.size()), column(static_cast<std::size_t>(ny));
  for (std::size_t i = 0; i < seed.size(); ++i) f[i] = seed[i] ? 0.0 : kFar;
  std::vector<int> v;
  std::vector<double> z;
  // Columns (along y), then rows (along x) of the columns' result.
  for (int i = 0; i < nx; ++i) {
    envelope_1d(f.data() + i, w, ny, column.data(), v, z);
    for (int j = 0; j < ny; ++j) f[std::size_t(j) * w + std::size_t(i)] = column[std::size_t(j)];
  }
  for (int j = 0; j < ny; ++j) envelope_1d(f.data() + std::size_t(j) * w, 1, nx, out.data() + std::size_t(j) * w, v, z);
  for (double& d : out)
    if (d >= 0.5 * kFar) d = kNoSeed;
}

void squared_distance_transform_naive(std::span<const char> seed, int nx, int ny, std::span<double> out) {
  check(seed, nx, ny, out);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      double best = kNoSeed;
      for (int b = 0; b < ny; ++b)
        for (int a = 0; a < nx; ++a)
          if (seed[std::size_t(b) * std::size_t(nx) + std::size_t(a)])
            best = std::min(best, double(i - a) * double(i - a) + double(j - b) * double(j - b));
      out[std::size_t(j) * std::size_t(nx) + std::size_t(i)] = best;
    }
}

}  // namespace marangoni::kernels

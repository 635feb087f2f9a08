#include "marangoni/solvers/fe_mesh.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

namespace marangoni::solvers {
namespace {

using Triplets = std::vector<Eigen::Triplet<double>>;

// 1-D linear-element matrices on the n - 1 interior nodes of n elements of size h.
Eigen::SparseMatrix<double> tridiagonal(std::size_t n, double diagonal, double off) {
  const int m = int(n) - 1;
  Triplets t;
  for (int i = 0; i < m; ++i) {
    t.emplace_back(i, i, diagonal);
    if (i + 1 < m) {
      t.emplace_back(i, i + 1, off);
      t.emplace_back(i + 1, i, off);
    }
  }
  Eigen::SparseMatrix<double> a(m, m);
  a.setFromTriplets(t.begin(), t.end());
  return a;
}

Eigen::SparseMatrix<double> kron(const Eigen::SparseMatrix<double>& a,
                                 const Eigen::SparseMatrix<double>& b) {
  Triplets t;
  for (int ca = 0; ca < a.outerSize(); ++ca)
    for (Eigen::SparseMatrix<double>::InnerIterator ia(a, ca); ia; ++ia)
      for (int cb = 0; cb < b.outerSize(); ++cb)
        for (Eigen::SparseMatrix<double>::InnerIterator ib(b, cb); ib; ++ib)
          t.emplace_back(int(ia.row()) * int(b.rows()) + int(ib.row()),
                         int(ia.col()) * int(b.cols()) + int(ib.col()), ia.value() * ib.value());
  Eigen::SparseMatrix<double> k(a.rows() * b.rows(), a.cols() * b.cols());
  k.setFromTriplets(t.begin(), t.end());
  return k;
}

// Shape functions of the unit square in the order (0,0), (1,0), (0,1), (1,1).
void shape(double u, double v, double n[4]) {
  n[0] = (1 - u) * (1 - v);
  n[1] = u * (1 - v);
  n[2] = (1 - u) * v;
  n[3] = u * v;
}

}  // namespace

bool RectMesh::Create(const Box& domain, double element_size, RectMesh* mesh, std::string* error) {
  const double lx = domain.upper.x() - domain.lower.x(), ly = domain.upper.y() - domain.lower.y();
  if (!(element_size > 0.0) || !std::isfinite(element_size)) {
    *error = "the element size must be > 0 (m)";
    return false;
  }
  if (!(lx > 0.0 && ly > 0.0)) {
    *error = "the domain must have positive extent";
    return false;
  }
  if (!std::isfinite(lx) || !std::isfinite(ly)) {
    *error = "the domain's extent is not a finite number (m)";
    return false;
  }
  // The counts are formed in double and checked before any integer conversion:
  // lround of 1e21 is undefined behaviour. 1e7 elements per axis is far beyond
  // any mesh that fits in memory (the resource estimate refuses much less).
  constexpr double kMaxPerAxis = 1e7;
  const double rx = std::round(lx / element_size), ry = std::round(ly / element_size);
  if (!(rx <= kMaxPerAxis && ry <= kMaxPerAxis)) {
    char text[160];
    std::snprintf(text, sizeof text, "the element size gives %.3g x %.3g elements; at most %.0e per axis",
                  rx, ry, kMaxPerAxis);
    *error = text;
    return false;
  }
  const auto nx = std::size_t(rx), ny = std::size_t(ry);
  if (nx < 2 || ny < 2) {
    *error = "the element size is larger than half the domain: no interior node is left";
    return false;
  }
  mesh->domain_ = domain;
  mesh->nx_ = nx;
  mesh->ny_ = ny;
  mesh->hx_ = lx / double(nx);
  mesh->hy_ = ly / double(ny);
  return true;
}

Eigen::SparseMatrix<double> RectMesh::mass() const {
  const auto mx = tridiagonal(nx_, 4.0 * hx_ / 6.0, hx_ / 6.0);
  const auto my = tridiagonal(ny_, 4.0 * hy_ / 6.0, hy_ / 6.0);
  return kron(my, mx);
}

Eigen::SparseMatrix<double> RectMesh::stiffness() const {
  const auto mx = tridiagonal(nx_, 4.0 * hx_ / 6.0, hx_ / 6.0);
  const auto my = tridiagonal(ny_, 4.0 * hy_ / 6.0, hy_ / 6.0);
  const auto kx = tridiagonal(nx_, 2.0 / hx_, -1.0 / hx_);
  const auto ky = tridiagonal(ny_, 2.0 / hy_, -1.0 / hy_);
  return Eigen::SparseMatrix<double>(kron(ky, mx) + kron(my, kx));
}

void RectMesh::apply(double a, double b, std::span<const double> w, std::span<double> out) const {
  // Mbar = m_y (x) m_x and Kbar = k_y (x) m_x + m_y (x) k_x with m = h/6 [1 4 1],
  // k = 1/h [-1 2 -1]: four coefficients, centre, x-neighbours, y-neighbours, corners.
  const double mx0 = 4 * hx_ / 6, mx1 = hx_ / 6, my0 = 4 * hy_ / 6, my1 = hy_ / 6;
  const double kx0 = 2 / hx_, kx1 = -1 / hx_, ky0 = 2 / hy_, ky1 = -1 / hy_;
  const double c0 = a * my0 * mx0 + b * (ky0 * mx0 + my0 * kx0);
  const double cx = a * my0 * mx1 + b * (ky0 * mx1 + my0 * kx1);
  const double cy = a * my1 * mx0 + b * (ky1 * mx0 + my1 * kx0);
  const double cd = a * my1 * mx1 + b * (ky1 * mx1 + my1 * kx1);
  const std::size_t nx = nx_ - 1, ny = ny_ - 1;  // free nodes per row, rows
  // Missing neighbour rows (the Dirichlet boundary) read a row of zeros, so
  // the interior loop has no branches and vectorises.
  const std::vector<double> zero(nx, 0.0);
  for (std::size_t j = 0; j < ny; ++j) {
    const double* r = w.data() + j * nx;
    const double* dn = j > 0 ? r - nx : zero.data();
    const double* up = j + 1 < ny ? r + nx : zero.data();
    double* o = out.data() + j * nx;
    auto at = [&](const double* row, std::size_t i) { return i < nx ? row[i] : 0.0; };
    auto edge = [&](std::size_t i) {  // i = 0 or nx - 1: one side is the boundary
      const double l = i > 0 ? r[i - 1] : 0.0, bl = i > 0 ? dn[i - 1] : 0.0, tl = i > 0 ? up[i - 1] : 0.0;
      o[i] = c0 * r[i] + cx * (l + at(r, i + 1)) + cy * (dn[i] + up[i]) + cd * (bl + at(dn, i + 1) + tl + at(up, i + 1));
    };
    edge(0);
    for (std::size_t i = 1; i + 1 < nx; ++i)
      o[i] = c0 * r[i] + cx * (r[i - 1] + r[i + 1]) + cy * (dn[i] + up[i]) +
             cd * (dn[i - 1] + dn[i + 1] + up[i - 1] + up[i + 1]);
    if (nx > 1) edge(nx - 1);
  }
}

void RectMesh::assemble_by_elements(Eigen::SparseMatrix<double>* mass,
                                    Eigen::SparseMatrix<double>* stiffness, bool all_nodes) const {
  // Q4 element matrices of an hx x hy rectangle by 2x2 Gauss quadrature
  // (exact for these bilinear products).
  const double g = 0.5 / std::sqrt(3.0);
  const double pts[2] = {0.5 - g, 0.5 + g};
  double me[4][4] = {}, ke[4][4] = {};
  for (double u : pts) {
    for (double v : pts) {
      double n[4];
      shape(u, v, n);
      const double dndx[4] = {-(1 - v) / hx_, (1 - v) / hx_, -v / hx_, v / hx_};
      const double dndy[4] = {-(1 - u) / hy_, -u / hy_, (1 - u) / hy_, u / hy_};
      const double w = 0.25 * hx_ * hy_;
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
          me[a][b] += w * n[a] * n[b];
          ke[a][b] += w * (dndx[a] * dndx[b] + dndy[a] * dndy[b]);
        }
    }
  }
  Triplets tm, tk;
  for (std::size_t ej = 0; ej < ny_; ++ej)
    for (std::size_t ei = 0; ei < nx_; ++ei) {
      auto id = [&](std::size_t i, std::size_t j) {
        return all_nodes ? int(j * (nx_ + 1) + i) : free_index(i, j);
      };
      const int ids[4] = {id(ei, ej), id(ei + 1, ej), id(ei, ej + 1), id(ei + 1, ej + 1)};
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b)
          if (ids[a] >= 0 && ids[b] >= 0) {
            tm.emplace_back(ids[a], ids[b], me[a][b]);
            tk.emplace_back(ids[a], ids[b], ke[a][b]);
          }
    }
  const int n = all_nodes ? int((nx_ + 1) * (ny_ + 1)) : int(free_count());
  mass->resize(n, n);
  stiffness->resize(n, n);
  mass->setFromTriplets(tm.begin(), tm.end());
  stiffness->setFromTriplets(tk.begin(), tk.end());
}

bool RectMesh::locate(const Vec2& x, std::size_t* ei, std::size_t* ej, double* u, double* v) const {
  const double fx = (x.x() - domain_.lower.x()) / hx_, fy = (x.y() - domain_.lower.y()) / hy_;
  if (!(fx >= 0.0 && fy >= 0.0 && fx <= double(nx_) && fy <= double(ny_))) return false;
  *ei = std::min(std::size_t(fx), nx_ - 1);
  *ej = std::min(std::size_t(fy), ny_ - 1);
  *u = fx - double(*ei);
  *v = fy - double(*ej);
  return true;
}

SparseLoad RectMesh::point_load(const Vec2& x) const {
  SparseLoad load;
  std::size_t ei, ej;
  double u, v, n[4];
  if (!locate(x, &ei, &ej, &u, &v)) return load;
  shape(u, v, n);  // (2.64): f_i = N_i(x_L) per watt
  const int ids[4] = {free_index(ei, ej), free_index(ei + 1, ej), free_index(ei, ej + 1),
                      free_index(ei + 1, ej + 1)};
  for (int a = 0; a < 4; ++a)
    if (ids[a] >= 0 && n[a] != 0.0) load.emplace_back(ids[a], n[a]);
  return load;
}

std::vector<double> RectMesh::axis_quadrature_load(double c, double lower, double h,
                                                   std::size_t n, double rl, std::size_t* first) {
  // (2.65) per axis, psi_x = sqrt(2/pi)/r_L exp(-2 (x - c)^2 / r_L^2), by 4-point
  // Gauss-Legendre per element over the elements within 4 r_L (the intensity
  // there is below exp(-32) of the peak).
  static const double p[4] = {0.0694318442029737, 0.3300094782075719, 0.6699905217924281,
                              0.9305681557970263};
  static const double wq[4] = {0.1739274225687269, 0.3260725774312731, 0.3260725774312731,
                               0.1739274225687269};
  const double reach = 4.0 * rl, peak = std::sqrt(2.0 / std::numbers::pi) / rl;
  // Clamped in double before the conversion (a far spot must not overflow it).
  const double nd = double(n);
  const auto e0 = std::size_t(std::clamp(std::floor((c - reach - lower) / h), 0.0, nd));
  const auto e1 = std::size_t(std::clamp(std::ceil((c + reach - lower) / h), 0.0, nd));
  std::vector<double> f(e1 > e0 ? e1 - e0 + 1 : 0, 0.0);
  for (std::size_t e = e0; e < e1; ++e)
    for (int q = 0; q < 4; ++q) {
      const double xq = lower + (double(e) + p[q]) * h;
      const double psi = peak * std::exp(-2.0 * (xq - c) * (xq - c) / (rl * rl));
      f[e - e0] += wq[q] * h * (1.0 - p[q]) * psi;
      f[e - e0 + 1] += wq[q] * h * p[q] * psi;
    }
  *first = e0;
  return f;
}

SparseLoad RectMesh::gaussian_load_quadrature(const Vec2& x, double rl) const {
  // O(support) exps, not O(support^2): the load is the outer product of two axes.
  std::size_t i0, j0;
  const auto fx = axis_quadrature_load(x.x(), domain_.lower.x(), hx_, nx_, rl, &i0);
  const auto fy = axis_quadrature_load(x.y(), domain_.lower.y(), hy_, ny_, rl, &j0);
  SparseLoad load;
  for (std::size_t b = 0; b < fy.size(); ++b)
    for (std::size_t a = 0; a < fx.size(); ++a) {
      const int f = free_index(i0 + a, j0 + b);
      const double v = fx[a] * fy[b];
      if (f >= 0 && v != 0.0) load.emplace_back(f, v);
    }
  return load;
}

SparseLoad RectMesh::gaussian_load_partition(const Vec2& x, double rl) const {
  // (2.66)-(2.67): weights psi(x_i) at the nodes, normalised so that the loads
  // add up to the power (one watt) before the boundary nodes are dropped.
  const double reach = 4.0 * rl;
  SparseLoad load;
  double total = 0.0;
  for (std::size_t j = 0; j <= ny_; ++j)
    for (std::size_t i = 0; i <= nx_; ++i) {
      const Vec2 p = node(i, j);
      if ((p - x).squaredNorm() > reach * reach) continue;
      const double w = std::exp(-2.0 * (p - x).squaredNorm() / (rl * rl));
      total += w;
      const int f = free_index(i, j);
      if (f >= 0) load.emplace_back(f, w);
    }
  if (total > 0.0)
    for (auto& [i, v] : load) v /= total;
  return load;
}

double RectMesh::value_at(std::span<const double> w, const Vec2& x) const {
  return value_with([&](std::size_t i, std::size_t j) { return nodal(w, i, j); }, x);
}

Vec2 RectMesh::gradient_at(std::span<const double> w, const Vec2& x) const {
  return gradient_with([&](std::size_t i, std::size_t j) { return nodal(w, i, j); }, x);
}

Vec2 RectMesh::recovered_gradient_at(std::span<const double> w, const Vec2& x) const {
  return recovered_gradient_with([&](std::size_t i, std::size_t j) { return nodal(w, i, j); }, x);
}

double RectMesh::integral(std::span<const double> w) const {
  // Every interior basis function integrates to hx hy.
  double s = 0.0;
  for (double v : w) s += v;
  return s * hx_ * hy_;
}

}  // namespace marangoni::solvers

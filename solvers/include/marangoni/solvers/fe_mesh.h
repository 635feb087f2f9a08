// A structured rectangle of bilinear Q4 elements (seed §2.3.2) with a
// homogeneous Dirichlet boundary (w = 0 on every boundary node). Only the
// free (interior) nodes carry unknowns, numbered row by row:
//   free(i, j) = (j - 1)(nx - 1) + (i - 1),  1 <= i <= nx - 1, 1 <= j <= ny - 1,
// node (i, j) at (x0 + i hx, y0 + j hy). CHOLMOD reorders for a sparse factor.
//
// On this mesh the matrices of (2.61)-(2.62) are Kronecker sums of the 1-D
// linear-element matrices m = h/6 tridiag(1, 4, 1), k = 1/h tridiag(-1, 2, -1):
//   Mbar_ff = m_y (x) m_x,   Kbar_ff = k_y (x) m_x + m_y (x) k_x,
// which is exactly what element-by-element Q4 assembly gives (tested).
#pragma once

#include <Eigen/SparseCore>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::solvers {

// A nodal load: (free-node index, value) pairs.
using SparseLoad = std::vector<std::pair<int, double>>;

class RectMesh {
 public:
  // Elements of size about `element_size` (m) along both axes, adjusted so
  // that a whole number fits. Fails (message in *error) when the element is
  // larger than half the domain or not positive.
  static bool Create(const Box& domain, double element_size, RectMesh* mesh, std::string* error);

  std::size_t nx() const { return nx_; }  // elements along x
  std::size_t ny() const { return ny_; }
  double hx() const { return hx_; }
  double hy() const { return hy_; }
  const Box& domain() const { return domain_; }
  std::size_t free_count() const { return (nx_ - 1) * (ny_ - 1); }
  Vec2 node(std::size_t i, std::size_t j) const {
    return {domain_.lower.x() + double(i) * hx_, domain_.lower.y() + double(j) * hy_};
  }

  Eigen::SparseMatrix<double> mass() const;       // Mbar_ff, m^2
  Eigen::SparseMatrix<double> stiffness() const;  // Kbar_ff, dimensionless
  // out = (a Mbar_ff + b Kbar_ff) w on the free nodes, as the 9-point stencil
  // the Kronecker structure gives (no index arrays: the CN step's multiply).
  void apply(double a, double b, std::span<const double> w, std::span<double> out) const;

  // Element-by-element Q4 assembly (the naive twin of the above): on the free
  // nodes, or on all (nx+1)(ny+1) nodes (index j (nx+1) + i) before the
  // boundary conditions.
  void assemble_by_elements(Eigen::SparseMatrix<double>* mass, Eigen::SparseMatrix<double>* stiffness,
                            bool all_nodes = false) const;

  // Nodal loads per watt of absorbed power (the beta l_z factor is the
  // caller's): the point source (2.64), a Gaussian beam of radius r_L by
  // 4x4 Gauss quadrature per element (2.65), or by the energy-conserving
  // partition (2.66)-(2.67). Loads on boundary nodes are dropped.
  SparseLoad point_load(const Vec2& x) const;
  SparseLoad gaussian_load_quadrature(const Vec2& x, double beam_radius) const;
  SparseLoad gaussian_load_partition(const Vec2& x, double beam_radius) const;
  // One axis of the separable quadrature load: the Gaussian, the shape
  // functions and the 4x4 rule all factor, f_ij = fx_i fy_j. Loads per watt on
  // the axis' nodes first, first + 1, ... (of 0..n, boundary nodes included).
  static std::vector<double> axis_quadrature_load(double centre, double lower, double h,
                                                  std::size_t n, double beam_radius,
                                                  std::size_t* first);

  // The field of free-node values w at x (bilinear; 0 outside the domain) and
  // its gradient B(x) w (2.60).
  double value_at(std::span<const double> w, const Vec2& x) const;
  Vec2 gradient_at(std::span<const double> w, const Vec2& x) const;
  // A recovered gradient: central differences at the nodes (one-sided on the
  // boundary), interpolated bilinearly. Second order in h where (2.60) is first
  // order, and continuous across element edges.
  Vec2 recovered_gradient_at(std::span<const double> w, const Vec2& x) const;
  // The same three for a field given by a nodal accessor w(i, j) on all nodes
  // (0 <= i <= nx, 0 <= j <= ny; callers return 0 on the boundary), and the
  // element containing x: what the spectral model probes through.
  template <class Nodal>
  double value_with(const Nodal& w, const Vec2& x) const;
  template <class Nodal>
  Vec2 gradient_with(const Nodal& w, const Vec2& x) const;
  template <class Nodal>
  Vec2 recovered_gradient_with(const Nodal& w, const Vec2& x) const;
  bool locate(const Vec2& x, std::size_t* ei, std::size_t* ej, double* u, double* v) const;

  // Integral of the field over the domain (m^2 K): sum_i w_i integral(N_i).
  double integral(std::span<const double> w) const;

 private:
  // Free index of node (i, j), or -1 on the boundary.
  int free_index(std::size_t i, std::size_t j) const {
    if (i == 0 || j == 0 || i >= nx_ || j >= ny_) return -1;
    return int((j - 1) * (nx_ - 1) + (i - 1));
  }
  double nodal(std::span<const double> w, std::size_t i, std::size_t j) const {
    const int f = free_index(i, j);
    return f < 0 ? 0.0 : w[std::size_t(f)];
  }
  Box domain_;
  std::size_t nx_ = 0, ny_ = 0;
  double hx_ = 0.0, hy_ = 0.0;
};

template <class Nodal>
double RectMesh::value_with(const Nodal& w, const Vec2& x) const {
  std::size_t ei, ej;
  double u, v;
  if (!locate(x, &ei, &ej, &u, &v)) return 0.0;
  return (1 - u) * (1 - v) * w(ei, ej) + u * (1 - v) * w(ei + 1, ej) + (1 - u) * v * w(ei, ej + 1) +
         u * v * w(ei + 1, ej + 1);
}

template <class Nodal>
Vec2 RectMesh::gradient_with(const Nodal& w, const Vec2& x) const {
  std::size_t ei, ej;
  double u, v;
  if (!locate(x, &ei, &ej, &u, &v)) return Vec2::Zero();
  const double w00 = w(ei, ej), w10 = w(ei + 1, ej), w01 = w(ei, ej + 1), w11 = w(ei + 1, ej + 1);
  // (2.60): B(x) w with B = grad N.
  return {((1 - v) * (w10 - w00) + v * (w11 - w01)) / hx_,
          ((1 - u) * (w01 - w00) + u * (w11 - w10)) / hy_};
}

template <class Nodal>
Vec2 RectMesh::recovered_gradient_with(const Nodal& w, const Vec2& x) const {
  std::size_t ei, ej;
  double u, v;
  if (!locate(x, &ei, &ej, &u, &v)) return Vec2::Zero();
  auto nodal_gradient = [&](std::size_t i, std::size_t j) {
    const std::size_t il = i > 0 ? i - 1 : i, ir = i < nx_ ? i + 1 : i;
    const std::size_t jl = j > 0 ? j - 1 : j, jr = j < ny_ ? j + 1 : j;
    return Vec2((w(ir, j) - w(il, j)) / (double(ir - il) * hx_),
                (w(i, jr) - w(i, jl)) / (double(jr - jl) * hy_));
  };
  return (1 - u) * (1 - v) * nodal_gradient(ei, ej) + u * (1 - v) * nodal_gradient(ei + 1, ej) +
         (1 - u) * v * nodal_gradient(ei, ej + 1) + u * v * nodal_gradient(ei + 1, ej + 1);
}

}  // namespace marangoni::solvers

// An unstructured 2-D mesh of linear triangles (P1) and bilinear quadrilaterals
// (Q4, isoparametric), mixed if need be (seed §2.3.2 on any domain: the 90 mm
// Petri dish of Tab. 3.1 instead of the rectangle). Every node carries an
// unknown before the wall condition is applied; the boundary is the set of
// edges used by one cell only.
//
// The matrices are those of (2.61)-(2.62) without the physical factors,
//   Mbar_ij = integral(N_i N_j dA),  Kbar_ij = integral(grad N_i . grad N_j dA),
// and the wall's  Gbar_ij = integral over the boundary of N_i N_j ds  for a
// Robin (heat-loss) wall. Triangles are integrated exactly, quadrilaterals by
// 2x2 Gauss points (exact on parallelograms, where the integrands are
// polynomial), so on a uniform rectangle of Q4 cells the matrices are those of
// RectMesh bit for bit up to the order of summation.
//
// Point location walks a uniform bucket grid over the bounding box; the
// inverse map of a quadrilateral is Newton's method (one step on a
// parallelogram).
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <array>
#include <span>
#include <string>
#include <vector>

#include "marangoni/solvers/fe_mesh.h"
#include "marangoni/solvers/types.h"

namespace marangoni::solvers {

// One cell: three (triangle) or four (quadrilateral) node indices in
// counter-clockwise order; node[3] = -1 for a triangle.
struct Cell {
  std::array<int, 4> node = {-1, -1, -1, -1};
  int size() const { return node[3] < 0 ? 3 : 4; }
};

// A point located in a cell: its nodes and their shape functions and
// gradients there (1/m).
struct CellPoint {
  int cell = -1;
  int count = 0;
  std::array<int, 4> node = {-1, -1, -1, -1};
  std::array<double, 4> shape = {};
  std::array<Vec2, 4> grad = {};
};

class Mesh2D {
 public:
  // Validates and builds: at least one cell; node indices in range and
  // distinct within a cell; finite coordinates; no degenerate cell (area below
  // 1e-12 of the mean) and no inverted one (a cell whose orientation is
  // opposite to the rest, or a quadrilateral that is not convex); no edge
  // shared by more than two cells. A mesh that is clockwise throughout is
  // turned around; nodes no cell uses are dropped (renumbered). Returns false
  // with *error naming the cell (0-based, in the given order) on bad input.
  // *bad_cell (when given) is the offending cell, or -1.
  static bool Create(std::vector<Vec2> nodes, std::vector<Cell> cells, Mesh2D* mesh,
                     std::string* error, int* bad_cell = nullptr);
  // A disc of `radius` (m) centred at `centre`, in-project: concentric rings
  // of nodes, ring spacing and the spacing along each ring about h(r), with
  // h = `element_size` up to `fine_radius` and growing linearly to
  // `wall_element_size` at the wall (both equal: uniform). Triangles.
  static bool Disc(const Vec2& centre, double radius, double element_size, double fine_radius,
                   double wall_element_size, Mesh2D* mesh, std::string* error);
  // The node count Disc would produce (no allocation beyond the ring radii;
  // infinity when the sizes are not valid or give more than 2e4 rings).
  static double DiscNodeCount(double radius, double element_size, double fine_radius,
                              double wall_element_size);
  // The rectangle as RectMesh lays it out: nx x ny Q4 cells (node j (nx+1) + i),
  // or each cell cut into two triangles along its diagonal.
  static bool Rectangle(const Box& box, double element_size, bool triangles, Mesh2D* mesh,
                        std::string* error);

  std::size_t node_count() const { return nodes_.size(); }
  std::size_t cell_count() const { return cells_.size(); }
  const std::vector<Vec2>& nodes() const { return nodes_; }
  const std::vector<Cell>& cells() const { return cells_; }
  // Whether node i lies on the boundary; the boundary edges (node pairs).
  bool on_boundary(std::size_t i) const { return boundary_node_[i] != 0; }
  const std::vector<std::array<int, 2>>& boundary_edges() const { return boundary_edges_; }
  const Box& bounding_box() const { return box_; }
  double area() const { return area_; }
  // Edge lengths: the smallest and the largest (m).
  double min_edge() const { return min_edge_; }
  double max_edge() const { return max_edge_; }

  // Assembly on all nodes (index = node): Mbar, Kbar and Gbar as above.
  void assemble(Eigen::SparseMatrix<double>* mass, Eigen::SparseMatrix<double>* stiffness,
                Eigen::SparseMatrix<double>* wall_mass) const;
  // One cell's Mbar and Kbar (the leading size x size block), as assemble adds them.
  void element_matrices(std::size_t cell, Eigen::Matrix4d* mass, Eigen::Matrix4d* stiffness) const;
  // The cell each boundary edge belongs to (in the order of boundary_edges()).
  const std::vector<int>& boundary_edge_cells() const { return boundary_edge_cell_; }
  // The integral of every shape function (m^2): integral(w dA) = weights . w.
  const std::vector<double>& integral_weights() const { return weights_; }

  // Locates x: false when it is outside every cell (a tolerance of 1e-9 of
  // the cell size admits points on the boundary).
  bool locate(const Vec2& x, CellPoint* p) const;
  bool contains(const Vec2& x) const {
    CellPoint p;
    return locate(x, &p);
  }
  // The cell containing x, or the cells touching the disc of `radius` around x
  // (by their bounding boxes).
  void cells_near(const Vec2& x, double radius, std::vector<int>* out) const;

  // Nodal loads per watt on all nodes (the beta l_z factor is the caller's):
  // the point source (2.64), a Gaussian beam of radius r_L by quadrature per
  // cell (2.65: a 7-point degree-5 rule per triangle, 4x4 Gauss points per
  // quadrilateral, over the cells within 4 r_L), or the energy-conserving
  // partition (2.66)-(2.67) over the nodes within 4 r_L.
  SparseLoad point_load(const Vec2& x) const;
  SparseLoad gaussian_load_quadrature(const Vec2& x, double beam_radius) const;
  // Its naive twin: the same sums through cells_near and a sort-and-merge
  // (the fast one sums the same cell terms in another order: equal to rounding).
  SparseLoad gaussian_load_quadrature_naive(const Vec2& x, double beam_radius) const;
  SparseLoad gaussian_load_partition(const Vec2& x, double beam_radius) const;

  // Gradient recovery: the nodal gradient is the area-weighted mean of the
  // incident cells' gradients at the node (on a uniform Q4 grid: central
  // differences inside, one-sided at the wall, as RectMesh). As sparse
  // operators on all nodes: (gx w)_i, (gy w)_i.
  void recovery_operators(Eigen::SparseMatrix<double>* gx, Eigen::SparseMatrix<double>* gy) const;

 private:
  bool finish(std::string* error);
  void compute_integral_weights();
  bool locate_in(int c, const Vec2& x, CellPoint* p) const;
  // The buckets [i0, i1] x [j0, j1] that the square of half-width radius
  // around x touches; false when it misses the mesh's box.
  struct BucketRange {
    std::size_t i0 = 0, i1 = 0, j0 = 0, j1 = 0;
  };
  bool bucket_range(const Vec2& x, double radius, BucketRange* range) const;
  std::vector<Vec2> nodes_;
  std::vector<Cell> cells_;
  std::vector<char> boundary_node_;
  std::vector<std::array<int, 2>> boundary_edges_;
  std::vector<int> boundary_edge_cell_;
  Box box_;
  double area_ = 0.0, min_edge_ = 0.0, max_edge_ = 0.0;
  std::vector<double> weights_;  // integral(N_i dA)
  // Bucket grid: cells whose bounding box touches bucket (bx, by).
  double bucket_ = 0.0;
  std::size_t bnx_ = 0, bny_ = 0;
  std::vector<std::vector<int>> buckets_;
};

// Reads a Gmsh mesh file (MSH 2.2 or 4.1, ASCII): its 3-node triangles (type
// 2) and 4-node quadrilaterals (type 3); points and lines are skipped, any
// other element type is refused. Coordinates are multiplied by `scale` (Gmsh
// files are usually in mm: scale 1e-3 gives m); z must be 0. On a malformed
// file returns false with *error as "file:line: reason"; Mesh2D::Create's
// checks follow (an inverted cell names its Gmsh element tag).
bool read_gmsh(const std::string& path, double scale, Mesh2D* mesh, std::string* error);

}  // namespace marangoni::solvers

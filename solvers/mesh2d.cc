#include "marangoni/solvers/mesh2d.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>
#include <cctype>

namespace marangoni::solvers {
namespace {

using Triplets = std::vector<Eigen::Triplet<double>>;

double cross(const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); }

// Twice the signed area of a polygon (shoelace).
double signed_area2(const std::vector<Vec2>& x, const Cell& c) {
  double s = 0.0;
  const int n = c.size();
  for (int a = 0; a < n; ++a) s += cross(x[std::size_t(c.node[a])], x[std::size_t(c.node[(a + 1) % n])]);
  return s;
}

// Bilinear shape functions of the unit square, corners (0,0), (1,0), (1,1),
// (0,1) (counter-clockwise, the Cell order), and their reference derivatives.
void quad_shape(double u, double v, double n[4], double du[4], double dv[4]) {
  n[0] = (1 - u) * (1 - v);
  n[1] = u * (1 - v);
  n[2] = u * v;
  n[3] = (1 - u) * v;
  du[0] = -(1 - v), du[1] = (1 - v), du[2] = v, du[3] = -v;
  dv[0] = -(1 - u), dv[1] = -u, dv[2] = u, dv[3] = (1 - u);
}

// The map of a quadrilateral at (u, v): x, the Jacobian's determinant and the
// physical gradients of the shape functions.
struct QuadMap {
  Vec2 x;
  double det = 0.0;
  double n[4];
  Vec2 grad[4];
};

QuadMap quad_map(const std::vector<Vec2>& nodes, const Cell& c, double u, double v) {
  QuadMap m;
  double du[4], dv[4];
  quad_shape(u, v, m.n, du, dv);
  Vec2 xu = Vec2::Zero(), xv = Vec2::Zero();
  m.x = Vec2::Zero();
  for (int a = 0; a < 4; ++a) {
    const Vec2& p = nodes[std::size_t(c.node[a])];
    m.x += m.n[a] * p;
    xu += du[a] * p;
    xv += dv[a] * p;
  }
  m.det = cross(xu, xv);
  // J = [xu xv]; grad N = J^-T (du, dv).
  for (int a = 0; a < 4; ++a)
    m.grad[a] = Vec2(xv.y() * du[a] - xu.y() * dv[a], -xv.x() * du[a] + xu.x() * dv[a]) / m.det;
  return m;
}

// Triangle gradients of the three shape functions (constant), 1/m.
void triangle_gradients(const Vec2& p0, const Vec2& p1, const Vec2& p2, Vec2 g[3]) {
  const double a2 = cross(p1 - p0, p2 - p0);
  g[0] = Vec2(p1.y() - p2.y(), p2.x() - p1.x()) / a2;
  g[1] = Vec2(p2.y() - p0.y(), p0.x() - p2.x()) / a2;
  g[2] = Vec2(p0.y() - p1.y(), p1.x() - p0.x()) / a2;
}

// Dunavant's 7-point rule, degree 5 (barycentric points; weights summing to 1).
constexpr double kA1 = 0.059715871789770, kB1 = 0.470142064105115;
constexpr double kA2 = 0.797426985353087, kB2 = 0.101286507323456;
constexpr double kDunavant7[7][3] = {{1.0 / 3, 1.0 / 3, 1.0 / 3}, {kA1, kB1, kB1}, {kB1, kA1, kB1}, {kB1, kB1, kA1},
                                     {kA2, kB2, kB2}, {kB2, kA2, kB2}, {kB2, kB2, kA2}};
constexpr double kDunavant7Weight[7] = {0.225, 0.132394152788506, 0.132394152788506, 0.132394152788506,
                                        0.125939180544827, 0.125939180544827, 0.125939180544827};
// 4-point Gauss-Legendre on [0, 1] per axis (quadrilaterals).
constexpr double kGauss4[4] = {0.0694318442029737, 0.3300094782075719, 0.6699905217924281, 0.9305681557970263};
constexpr double kGauss4Weight[4] = {0.1739274225687269, 0.3260725774312731, 0.3260725774312731, 0.1739274225687269};

// The squared distance from x to a cell's bounding box (0 inside it), m^2.
double squared_distance_to_box(const std::vector<Vec2>& nodes, const Cell& e, const Vec2& x) {
  Vec2 lo = nodes[std::size_t(e.node[0])], hi = lo;
  for (int k = 1; k < e.size(); ++k) {
    lo = lo.cwiseMin(nodes[std::size_t(e.node[k])]);
    hi = hi.cwiseMax(nodes[std::size_t(e.node[k])]);
  }
  return (x.cwiseMax(lo).cwiseMin(hi) - x).squaredNorm();
}

// Merges duplicate indices of a load (sorted by node).
SparseLoad merged(SparseLoad load) {
  std::sort(load.begin(), load.end());
  SparseLoad out;
  for (const auto& [i, v] : load) {
    if (!out.empty() && out.back().first == i) out.back().second += v;
    else out.emplace_back(i, v);
  }
  std::erase_if(out, [](const auto& e) { return e.second == 0.0; });
  return out;
}

}  // namespace

bool Mesh2D::Create(std::vector<Vec2> nodes, std::vector<Cell> cells, Mesh2D* mesh,
                    std::string* error, int* bad_cell) {
  auto fail = [&](int c, std::string text) {
    if (bad_cell) *bad_cell = c;
    *error = c >= 0 ? fmt::format("cell {}: {}", c, text) : text;
    return false;
  };
  if (bad_cell) *bad_cell = -1;
  if (cells.empty()) return fail(-1, "the mesh has no cells (triangles or quadrilaterals)");
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (!nodes[i].allFinite()) return fail(-1, fmt::format("node {} has a coordinate that is not a finite number", i));
    // Products of coordinates (areas, Jacobians) must not overflow.
    if (!(nodes[i].cwiseAbs().maxCoeff() <= 1e100))
      return fail(-1, fmt::format("node {} has a coordinate beyond 1e100 (m): areas would overflow", i));
  }
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const Cell& e = cells[c];
    const int n = e.size();
    for (int a = 0; a < n; ++a) {
      if (e.node[a] < 0 || std::size_t(e.node[a]) >= nodes.size())
        return fail(int(c), fmt::format("node index {} is out of range (the mesh has {} nodes)", e.node[a], nodes.size()));
      for (int b = 0; b < a; ++b)
        if (e.node[a] == e.node[b]) return fail(int(c), fmt::format("node {} appears twice (a degenerate cell)", e.node[a]));
    }
  }
  // Orientation: the sign most cells have; a cell of the other sign is inverted.
  std::vector<double> area2(cells.size());
  std::size_t negative = 0;
  for (std::size_t c = 0; c < cells.size(); ++c) {
    area2[c] = signed_area2(nodes, cells[c]);
    negative += area2[c] < 0.0;
  }
  for (std::size_t c = 0; c < cells.size(); ++c) {
    // Degenerate: the area below 1e-12 of its longest edge squared (scale-free).
    double longest = 0.0;
    const Cell& e = cells[c];
    for (int a = 0; a < e.size(); ++a)
      longest = std::max(longest, (nodes[std::size_t(e.node[a])] - nodes[std::size_t(e.node[(a + 1) % e.size()])]).squaredNorm());
    if (!(std::abs(area2[c]) > 1e-12 * longest) || !(longest > 0.0))
      return fail(int(c), "its area is zero (collinear or coincident nodes: a degenerate cell)");
  }
  const bool flip = 2 * negative > cells.size();
  for (std::size_t c = 0; c < cells.size(); ++c)
    if ((area2[c] < 0.0) != flip)
      return fail(int(c), flip ? "it is oriented counter-clockwise in a clockwise mesh (an inverted cell)"
                               : "it is oriented clockwise in a counter-clockwise mesh (an inverted cell)");
  if (flip)
    for (Cell& e : cells) std::reverse(e.node.begin(), e.node.begin() + e.size());
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const Cell& e = cells[c];
    if (e.size() != 4) continue;
    for (int a = 0; a < 4; ++a) {
      const Vec2& p = nodes[std::size_t(e.node[a])];
      const Vec2& q = nodes[std::size_t(e.node[(a + 1) % 4])];
      const Vec2& r = nodes[std::size_t(e.node[(a + 2) % 4])];
      if (!(cross(q - p, r - q) > 0.0))
        return fail(int(c), "the quadrilateral is not convex (its Jacobian changes sign: an inverted cell)");
    }
  }
  // Drop the nodes no cell uses (Gmsh keeps geometry points), renumbering.
  std::vector<int> index(nodes.size(), -1);
  for (const Cell& e : cells)
    for (int a = 0; a < e.size(); ++a) index[std::size_t(e.node[a])] = 0;
  std::vector<Vec2> used;
  for (std::size_t i = 0; i < nodes.size(); ++i)
    if (index[i] == 0) {
      index[i] = int(used.size());
      used.push_back(nodes[i]);
    }
  for (Cell& e : cells)
    for (int a = 0; a < e.size(); ++a) e.node[a] = index[std::size_t(e.node[a])];
  // Edges: used once on the boundary, twice inside, more is not a surface.
  std::map<std::pair<int, int>, std::pair<int, int>> edges;  // -> (count, first cell)
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const Cell& e = cells[c];
    for (int a = 0; a < e.size(); ++a) {
      const int p = e.node[a], q = e.node[(a + 1) % e.size()];
      auto& entry = edges[{std::min(p, q), std::max(p, q)}];
      if (entry.first == 0) entry.second = int(c);
      if (++entry.first > 2)
        return fail(int(c), fmt::format("its edge between nodes {} and {} is shared by more than two cells "
                                        "(overlapping or duplicated cells)", p, q));
    }
  }
  // Overlaps that share no edge: the angles of the cells round a node add up
  // to at most 2 pi (exactly 2 pi inside); a cell's centroid inside another cell.
  {
    std::vector<double> angle(used.size(), 0.0);
    for (const Cell& e : cells)
      for (int a = 0; a < e.size(); ++a) {
        const Vec2& p = used[std::size_t(e.node[a])];
        const Vec2 u = used[std::size_t(e.node[(a + 1) % e.size()])] - p;
        const Vec2 v = used[std::size_t(e.node[(a + e.size() - 1) % e.size()])] - p;
        angle[std::size_t(e.node[a])] += std::atan2(std::abs(cross(u, v)), u.dot(v));
      }
    for (std::size_t i = 0; i < used.size(); ++i)
      if (angle[i] > 2 * std::numbers::pi * (1 + 1e-9)) {
        for (std::size_t c = 0; c < cells.size(); ++c)
          for (int a = 0; a < cells[c].size(); ++a)
            if (cells[c].node[a] == int(i))
              return fail(int(c), fmt::format("cells overlap round node {}: their angles there add up to {:.4g} rad "
                                              "(more than 2 pi)", i, angle[i]));
      }
  }
  Mesh2D m;
  m.nodes_ = std::move(used);
  m.cells_ = std::move(cells);
  m.boundary_node_.assign(m.nodes_.size(), 0);
  for (const auto& [key, entry] : edges) {
    if (entry.first != 1) continue;
    // Keep the cell's orientation (the domain on the left).
    const Cell& e = m.cells_[std::size_t(entry.second)];
    std::array<int, 2> edge = {key.first, key.second};
    for (int a = 0; a < e.size(); ++a)
      if (e.node[a] == key.second && e.node[(a + 1) % e.size()] == key.first) edge = {key.second, key.first};
    m.boundary_edges_.push_back(edge);
    m.boundary_edge_cell_.push_back(entry.second);
    m.boundary_node_[std::size_t(key.first)] = m.boundary_node_[std::size_t(key.second)] = 1;
  }
  if (!m.finish(error)) return fail(-1, *error);
  for (std::size_t c = 0; c < m.cells_.size(); ++c) {
    const Cell& e = m.cells_[c];
    Vec2 centroid = Vec2::Zero();
    for (int a = 0; a < e.size(); ++a) centroid += m.nodes_[std::size_t(e.node[a])];
    centroid /= double(e.size());
    const Vec2 f = (centroid - m.box_.lower) / m.bucket_;
    const std::size_t bi = std::min(m.bnx_ - 1, std::size_t(std::max(0.0, f.x())));
    const std::size_t bj = std::min(m.bny_ - 1, std::size_t(std::max(0.0, f.y())));
    for (int other : m.buckets_[bj * m.bnx_ + bi]) {
      if (other == int(c)) continue;
      CellPoint p;
      // Strictly inside: every shape function clearly positive.
      if (m.locate_in(other, centroid, &p) &&
          *std::min_element(p.shape.begin(), p.shape.begin() + p.count) > 1e-6)
        return fail(std::max(int(c), other), fmt::format("it overlaps an earlier cell (the centroid of one lies inside "
                                                         "the other): cells {} and {} of the mesh", std::min(int(c), other),
                                                         std::max(int(c), other)));
    }
  }
  *mesh = std::move(m);
  return true;
}

bool Mesh2D::finish(std::string* error) {
  box_.lower = box_.upper = nodes_[0];
  for (const Vec2& p : nodes_) {
    box_.lower = box_.lower.cwiseMin(p);
    box_.upper = box_.upper.cwiseMax(p);
  }
  area_ = 0.0;
  min_edge_ = std::numeric_limits<double>::infinity();
  max_edge_ = 0.0;
  for (const Cell& e : cells_) {
    area_ += 0.5 * signed_area2(nodes_, e);
    for (int a = 0; a < e.size(); ++a) {
      const double l = (nodes_[std::size_t(e.node[a])] - nodes_[std::size_t(e.node[(a + 1) % e.size()])]).norm();
      min_edge_ = std::min(min_edge_, l);
      max_edge_ = std::max(max_edge_, l);
    }
  }
  compute_integral_weights();
  // About one cell per bucket on average, at most 4096 x 4096 buckets.
  const Vec2 extent = box_.upper - box_.lower;
  bucket_ = std::max({std::sqrt(area_ / double(cells_.size())), extent.maxCoeff() / 4096.0, 1e-300});
  const double bx = std::floor(extent.x() / bucket_) + 1, by = std::floor(extent.y() / bucket_) + 1;
  if (!(bx * by <= 1.7e7)) {
    *error = "the mesh's cells are too unequal for its point location (more than 1.7e7 buckets)";
    return false;
  }
  bnx_ = std::size_t(bx);
  bny_ = std::size_t(by);
  buckets_.assign(bnx_ * bny_, {});
  for (std::size_t c = 0; c < cells_.size(); ++c) {
    const Cell& e = cells_[c];
    Vec2 lo = nodes_[std::size_t(e.node[0])], hi = lo;
    for (int a = 1; a < e.size(); ++a) {
      lo = lo.cwiseMin(nodes_[std::size_t(e.node[a])]);
      hi = hi.cwiseMax(nodes_[std::size_t(e.node[a])]);
    }
    const auto i0 = std::size_t((lo.x() - box_.lower.x()) / bucket_), i1 = std::min(bnx_ - 1, std::size_t((hi.x() - box_.lower.x()) / bucket_));
    const auto j0 = std::size_t((lo.y() - box_.lower.y()) / bucket_), j1 = std::min(bny_ - 1, std::size_t((hi.y() - box_.lower.y()) / bucket_));
    for (std::size_t j = j0; j <= j1; ++j)
      for (std::size_t i = i0; i <= i1; ++i) buckets_[j * bnx_ + i].push_back(int(c));
  }
  return true;
}

namespace {

double disc_size_at(double r, double radius, double h, double fine_radius, double h_wall) {
  if (r <= fine_radius || fine_radius >= radius) return h;
  return h + (h_wall - h) * (r - std::max(fine_radius, 0.0)) / (radius - std::max(fine_radius, 0.0));
}

// Ring radii r_0 = 0 < r_1 < ... < r_K = radius, spacing h(r), then scaled.
std::vector<double> disc_rings(double radius, double h, double fine_radius, double h_wall) {
  std::vector<double> ring = {0.0};
  while (ring.back() < radius) ring.push_back(ring.back() + disc_size_at(ring.back(), radius, h, fine_radius, h_wall));
  if (ring.size() > 2 && ring.back() - radius > 0.5 * (ring.back() - ring[ring.size() - 2])) ring.pop_back();
  const double s = radius / ring.back();
  for (double& r : ring) r *= s;
  return ring;
}

}  // namespace

double Mesh2D::DiscNodeCount(double radius, double h, double fine_radius, double h_wall) {
  if (!(radius > 0.0 && h > 0.0 && h_wall > 0.0) || !std::isfinite(radius) || !std::isfinite(h) ||
      !std::isfinite(h_wall) || radius / std::min(h, h_wall) > 2e4)
    return std::numeric_limits<double>::infinity();
  double n = 1.0;
  for (double r : disc_rings(radius, h, fine_radius, h_wall))
    if (r > 0.0) n += std::max(6.0, std::round(2 * std::numbers::pi * r / disc_size_at(r, radius, h, fine_radius, h_wall)));
  return n;
}

bool Mesh2D::Disc(const Vec2& centre, double radius, double h, double fine_radius, double h_wall,
                  Mesh2D* mesh, std::string* error) {
  if (!(radius > 0.0 && std::isfinite(radius)) || !(h > 0.0) || !(h_wall > 0.0) ||
      !std::isfinite(h) || !std::isfinite(h_wall) || !centre.allFinite()) {
    *error = "the disc needs a finite radius > 0 and element sizes > 0 (m)";
    return false;
  }
  if (h > 0.5 * radius || h_wall > 0.5 * radius) {
    *error = "the element size is larger than half the disc's radius";
    return false;
  }
  if (radius / std::min(h, h_wall) > 2e4) {
    *error = "the element size gives more than 2e4 rings";
    return false;
  }
  if (!(DiscNodeCount(radius, h, fine_radius, h_wall) <= 2e7)) {
    *error = "the element sizes give more than 2e7 nodes";
    return false;
  }
  const std::vector<double> ring = disc_rings(radius, h, fine_radius, h_wall);
  auto size_at = [&](double r) { return disc_size_at(r, radius, h, fine_radius, h_wall); };
  std::vector<Vec2> nodes = {centre};
  std::vector<Cell> cells;
  std::vector<int> first = {0}, count = {1};
  std::vector<double> offset = {0.0};
  for (std::size_t k = 1; k < ring.size(); ++k) {
    const int n = std::max(6, int(std::lround(2 * std::numbers::pi * ring[k] / size_at(ring[k]))));
    first.push_back(int(nodes.size()));
    count.push_back(n);
    offset.push_back(k % 2 ? 0.0 : 0.5);
    for (int j = 0; j < n; ++j) {
      const double t = 2 * std::numbers::pi * (j + offset.back()) / n;
      nodes.push_back(centre + ring[k] * Vec2(std::cos(t), std::sin(t)));
    }
  }
  auto add = [&](int a, int b, int c) {
    Cell e;
    e.node = {a, b, c, -1};
    if (signed_area2(nodes, e) < 0) std::swap(e.node[1], e.node[2]);
    cells.push_back(e);
  };
  for (int j = 0; j < count[1]; ++j) add(0, first[1] + j, first[1] + (j + 1) % count[1]);
  // Zip ring k to ring k + 1 by angle.
  for (std::size_t k = 1; k + 1 < ring.size(); ++k) {
    const int na = count[k], nb = count[k + 1];
    auto ang_a = [&](int i) { return (i + offset[k]) / na; };
    auto ang_b = [&](int j) { return (j + offset[k + 1]) / nb; };
    int i = 0, j = 0;
    while (i < na || j < nb) {
      const bool step_a = j >= nb || (i < na && ang_a(i + 1) < ang_b(j + 1));
      const int ai = first[k] + i % na, bj = first[k + 1] + j % nb;
      if (step_a) {
        add(ai, first[k] + (i + 1) % na, bj);
        ++i;
      } else {
        add(ai, first[k + 1] + (j + 1) % nb, bj);
        ++j;
      }
    }
  }
  return Create(std::move(nodes), std::move(cells), mesh, error);
}

bool Mesh2D::Rectangle(const Box& box, double element_size, bool triangles, Mesh2D* mesh,
                       std::string* error) {
  RectMesh r;
  if (!RectMesh::Create(box, element_size, &r, error)) return false;
  const std::size_t nx = r.nx(), ny = r.ny();
  std::vector<Vec2> nodes;
  for (std::size_t j = 0; j <= ny; ++j)
    for (std::size_t i = 0; i <= nx; ++i) nodes.push_back(r.node(i, j));
  std::vector<Cell> cells;
  auto id = [&](std::size_t i, std::size_t j) { return int(j * (nx + 1) + i); };
  for (std::size_t j = 0; j < ny; ++j)
    for (std::size_t i = 0; i < nx; ++i) {
      const int a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      if (triangles) {
        cells.push_back(Cell{{a, b, c, -1}});
        cells.push_back(Cell{{a, c, d, -1}});
      } else {
        cells.push_back(Cell{{a, b, c, d}});
      }
    }
  return Create(std::move(nodes), std::move(cells), mesh, error);
}

void Mesh2D::assemble(Eigen::SparseMatrix<double>* mass, Eigen::SparseMatrix<double>* stiffness,
                      Eigen::SparseMatrix<double>* wall_mass) const {
  Triplets tm, tk, tg;
  for (std::size_t c = 0; c < cells_.size(); ++c) {
    const Cell& e = cells_[c];
    Eigen::Matrix4d me, ke;
    element_matrices(c, &me, &ke);
    for (int a = 0; a < e.size(); ++a)
      for (int b = 0; b < e.size(); ++b) {
        tm.emplace_back(e.node[a], e.node[b], me(a, b));
        tk.emplace_back(e.node[a], e.node[b], ke(a, b));
      }
  }
  for (const auto& edge : boundary_edges_) {
    const double l = (nodes_[std::size_t(edge[0])] - nodes_[std::size_t(edge[1])]).norm();
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b) tg.emplace_back(edge[a], edge[b], l / 6.0 * (a == b ? 2.0 : 1.0));
  }
  const int n = int(nodes_.size());
  for (auto [out, t] : {std::pair{mass, &tm}, std::pair{stiffness, &tk}, std::pair{wall_mass, &tg}}) {
    if (!out) continue;
    out->resize(n, n);
    out->setFromTriplets(t->begin(), t->end());
  }
}

void Mesh2D::element_matrices(std::size_t c, Eigen::Matrix4d* me, Eigen::Matrix4d* ke) const {
  const Cell& e = cells_[c];
  me->setZero();
  ke->setZero();
  if (e.size() == 3) {
    const Vec2 &p0 = nodes_[std::size_t(e.node[0])], &p1 = nodes_[std::size_t(e.node[1])], &p2 = nodes_[std::size_t(e.node[2])];
    Vec2 gr[3];
    triangle_gradients(p0, p1, p2, gr);
    const double area = 0.5 * cross(p1 - p0, p2 - p0);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        (*me)(a, b) = area / 12.0 * (a == b ? 2.0 : 1.0);
        (*ke)(a, b) = area * gr[a].dot(gr[b]);
      }
    return;
  }
  const double g = 0.5 / std::sqrt(3.0);
  for (double u : {0.5 - g, 0.5 + g})
    for (double v : {0.5 - g, 0.5 + g}) {
      const QuadMap q = quad_map(nodes_, e, u, v);
      const double w = 0.25 * q.det;
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
          (*me)(a, b) += w * q.n[a] * q.n[b];
          (*ke)(a, b) += w * q.grad[a].dot(q.grad[b]);
        }
    }
}

void Mesh2D::compute_integral_weights() {
  std::vector<double>& w = weights_;
  w.assign(nodes_.size(), 0.0);
  for (const Cell& e : cells_) {
    const double a = 0.5 * signed_area2(nodes_, e);
    if (e.size() == 3) {
      for (int k = 0; k < 3; ++k) w[std::size_t(e.node[k])] += a / 3.0;
    } else {
      const double g = 0.5 / std::sqrt(3.0);
      for (double u : {0.5 - g, 0.5 + g})
        for (double v : {0.5 - g, 0.5 + g}) {
          const QuadMap q = quad_map(nodes_, e, u, v);
          for (int k = 0; k < 4; ++k) w[std::size_t(e.node[k])] += 0.25 * q.det * q.n[k];
        }
    }
  }
}

bool Mesh2D::locate_in(int c, const Vec2& x, CellPoint* p) const {
  const Cell& e = cells_[std::size_t(c)];
  constexpr double kTol = 1e-9;
  if (e.size() == 3) {
    const Vec2 &p0 = nodes_[std::size_t(e.node[0])], &p1 = nodes_[std::size_t(e.node[1])], &p2 = nodes_[std::size_t(e.node[2])];
    const double a2 = cross(p1 - p0, p2 - p0);
    const double l1 = cross(x - p0, p2 - p0) / a2, l2 = cross(p1 - p0, x - p0) / a2, l0 = 1.0 - l1 - l2;
    if (!(l0 >= -kTol && l1 >= -kTol && l2 >= -kTol)) return false;
    p->cell = c;
    p->count = 3;
    p->node = e.node;
    p->shape = {l0, l1, l2, 0.0};
    Vec2 gr[3];
    triangle_gradients(p0, p1, p2, gr);
    p->grad = {gr[0], gr[1], gr[2], Vec2::Zero()};
    return true;
  }
  // Newton on x(u, v) = x from the centre; exact in one step on a parallelogram.
  double u = 0.5, v = 0.5;
  for (int it = 0; it < 20; ++it) {
    double n[4], du[4], dv[4];
    quad_shape(u, v, n, du, dv);
    Vec2 r = -x, xu = Vec2::Zero(), xv = Vec2::Zero();
    for (int a = 0; a < 4; ++a) {
      const Vec2& q = nodes_[std::size_t(e.node[a])];
      r += n[a] * q;
      xu += du[a] * q;
      xv += dv[a] * q;
    }
    const double det = cross(xu, xv);
    const double su = (xv.y() * r.x() - xv.x() * r.y()) / det, sv = (-xu.y() * r.x() + xu.x() * r.y()) / det;
    u -= su;
    v -= sv;
    if (std::abs(su) + std::abs(sv) < 1e-14) break;
    if (!(std::abs(u) < 10 && std::abs(v) < 10)) return false;
  }
  if (!(u >= -kTol && u <= 1 + kTol && v >= -kTol && v <= 1 + kTol)) return false;
  const QuadMap q = quad_map(nodes_, e, std::clamp(u, 0.0, 1.0), std::clamp(v, 0.0, 1.0));
  p->cell = c;
  p->count = 4;
  p->node = e.node;
  for (int a = 0; a < 4; ++a) {
    p->shape[std::size_t(a)] = q.n[a];
    p->grad[std::size_t(a)] = q.grad[a];
  }
  return true;
}

bool Mesh2D::locate(const Vec2& x, CellPoint* p) const {
  if (!x.allFinite()) return false;
  const Vec2 f = (x - box_.lower) / bucket_;
  const double tol = 1e-9;
  if (!(f.x() >= -tol && f.y() >= -tol && f.x() <= double(bnx_) + tol && f.y() <= double(bny_) + tol)) return false;
  const std::size_t i = std::min(bnx_ - 1, std::size_t(std::max(0.0, f.x())));
  const std::size_t j = std::min(bny_ - 1, std::size_t(std::max(0.0, f.y())));
  for (int c : buckets_[j * bnx_ + i])
    if (locate_in(c, x, p)) return true;
  return false;
}

bool Mesh2D::bucket_range(const Vec2& x, double radius, BucketRange* r) const {
  const Vec2 lo = (x.array() - radius).matrix(), hi = (x.array() + radius).matrix();
  if (hi.x() < box_.lower.x() || hi.y() < box_.lower.y() || lo.x() > box_.upper.x() || lo.y() > box_.upper.y())
    return false;
  auto index = [&](double v, double lower, std::size_t n) {
    return std::size_t(std::clamp(std::floor((v - lower) / bucket_), 0.0, double(n - 1)));
  };
  r->i0 = index(lo.x(), box_.lower.x(), bnx_);
  r->i1 = index(hi.x(), box_.lower.x(), bnx_);
  r->j0 = index(lo.y(), box_.lower.y(), bny_);
  r->j1 = index(hi.y(), box_.lower.y(), bny_);
  return true;
}

void Mesh2D::cells_near(const Vec2& x, double radius, std::vector<int>* out) const {
  out->clear();
  const Vec2 lo = (x.array() - radius).matrix(), hi = (x.array() + radius).matrix();
  BucketRange r;
  if (!bucket_range(x, radius, &r)) return;
  for (std::size_t j = r.j0; j <= r.j1; ++j)
    for (std::size_t i = r.i0; i <= r.i1; ++i)
      for (int c : buckets_[j * bnx_ + i]) out->push_back(c);
  std::sort(out->begin(), out->end());
  out->erase(std::unique(out->begin(), out->end()), out->end());
  std::erase_if(*out, [&](int c) {
    const Cell& e = cells_[std::size_t(c)];
    Vec2 a = nodes_[std::size_t(e.node[0])], b = a;
    for (int k = 1; k < e.size(); ++k) {
      a = a.cwiseMin(nodes_[std::size_t(e.node[k])]);
      b = b.cwiseMax(nodes_[std::size_t(e.node[k])]);
    }
    return b.x() < lo.x() || b.y() < lo.y() || a.x() > hi.x() || a.y() > hi.y();
  });
}

SparseLoad Mesh2D::point_load(const Vec2& x) const {
  CellPoint p;
  SparseLoad load;
  if (!locate(x, &p)) return load;
  for (int a = 0; a < p.count; ++a)  // (2.64): f_i = N_i(x_L) per watt
    if (p.shape[std::size_t(a)] != 0.0) load.emplace_back(p.node[std::size_t(a)], p.shape[std::size_t(a)]);
  return merged(std::move(load));
}

SparseLoad Mesh2D::gaussian_load_quadrature(const Vec2& x, double rl) const {
  // The same sums as gaussian_load_quadrature_naive, in another order: the
  // cells from the buckets once each (a stamp per cell, not a sort), the
  // nodal sums in a dense per-thread accumulator (not a sort of the ~6 k
  // entries and a merge), psi's exp vectorised over batches of triangles
  // (Eigen's, within an ulp or two of std::exp). The plant asks for one load
  // per T_MPC; on the dish's 0.14 mm band that was 2.2 ms, four CN steps.
  const double reach = 4.0 * rl, peak = 2.0 / (std::numbers::pi * rl * rl);
  const double inv_rl2 = 1.0 / (rl * rl);
  auto psi = [&](const Vec2& q) { return peak * std::exp(-2.0 * (q - x).squaredNorm() * inv_rl2); };
  thread_local std::vector<std::uint32_t> cell_stamp;
  thread_local std::uint32_t stamp = 0;
  thread_local std::vector<double> sum;    // per node, 0 outside the touched ones
  thread_local std::vector<int> touched;   // nodes with a sum
  if (cell_stamp.size() != cells_.size()) cell_stamp.assign(cells_.size(), 0);
  if (sum.size() != nodes_.size()) sum.assign(nodes_.size(), 0.0);
  if (++stamp == 0) {  // wrapped: clear the stamps
    std::fill(cell_stamp.begin(), cell_stamp.end(), 0);
    stamp = 1;
  }
  touched.clear();
  // Every touched sum is 0 again when this returns or throws (bad_alloc): the
  // next call on this thread starts from a clean accumulator.
  struct Clear {
    ~Clear() {
      for (int i : touched) sum[std::size_t(i)] = 0.0;
    }
  } clear_on_exit;
  auto add = [&](int node, double v) {
    double& s = sum[std::size_t(node)];
    if (s == 0.0) touched.push_back(node);  // (a node whose sum returns to 0 is pushed again: harmless)
    s += v;
  };
  // The triangles' quadrature points, batched: psi = peak exp(exponent).
  constexpr int kBatch = 64;
  Eigen::Array<double, 7 * kBatch, 1> exponent, value;
  std::array<int, kBatch> queued_cell{};
  std::array<double, kBatch> queued_area{};
  int queued = 0;
  auto flush_triangles = [&] {
    value.head(7 * queued) = exponent.head(7 * queued).exp();
    for (int t = 0; t < queued; ++t) {
      const Cell& e = cells_[std::size_t(queued_cell[std::size_t(t)])];
      double f[3] = {0, 0, 0};
      for (int q = 0; q < 7; ++q) {
        const double v = kDunavant7Weight[q] * queued_area[std::size_t(t)] * peak * value[7 * t + q];
        for (int a = 0; a < 3; ++a) f[a] += v * kDunavant7[q][a];
      }
      for (int a = 0; a < 3; ++a)
        if (f[a] != 0.0) add(e.node[a], f[a]);
    }
    queued = 0;
  };
  if (BucketRange r; bucket_range(x, reach, &r)) {
    for (std::size_t bj = r.j0; bj <= r.j1; ++bj)
      for (std::size_t bi = r.i0; bi <= r.i1; ++bi)
        for (int c : buckets_[bj * bnx_ + bi]) {
          if (cell_stamp[std::size_t(c)] == stamp) continue;
          cell_stamp[std::size_t(c)] = stamp;
          const Cell& e = cells_[std::size_t(c)];
          // The cell's box beyond the reach (cells_near's box test is implied).
          if (squared_distance_to_box(nodes_, e, x) > reach * reach) continue;
          if (e.size() == 3) {
            // Triangles are queued and their psi evaluated in batches (one
            // vectorised exp over the batch's 7-point rules, flush_triangles).
            if (queued == kBatch) flush_triangles();
            const Vec2 &p0 = nodes_[std::size_t(e.node[0])], &p1 = nodes_[std::size_t(e.node[1])],
                       &p2 = nodes_[std::size_t(e.node[2])];
            for (int q = 0; q < 7; ++q) {
              const Vec2 xq = kDunavant7[q][0] * p0 + kDunavant7[q][1] * p1 + kDunavant7[q][2] * p2;
              exponent[std::size_t(7 * queued + q)] = -2.0 * (xq - x).squaredNorm() * inv_rl2;
            }
            queued_cell[std::size_t(queued)] = c;
            queued_area[std::size_t(queued)] = 0.5 * cross(p1 - p0, p2 - p0);
            ++queued;
          } else {
            double f[4] = {0, 0, 0, 0};
            for (int qi = 0; qi < 4; ++qi)
              for (int qj = 0; qj < 4; ++qj) {
                const QuadMap m = quad_map(nodes_, e, kGauss4[qi], kGauss4[qj]);
                const double v = kGauss4Weight[qi] * kGauss4Weight[qj] * m.det * psi(m.x);
                for (int a = 0; a < 4; ++a) f[a] += v * m.n[a];
              }
            for (int a = 0; a < 4; ++a)
              if (f[a] != 0.0) add(e.node[a], f[a]);
          }
        }
  }
  flush_triangles();
  std::sort(touched.begin(), touched.end());
  touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
  double peak_load = 0.0;
  for (int i : touched) peak_load = std::max(peak_load, std::abs(sum[std::size_t(i)]));
  SparseLoad load;
  load.reserve(touched.size());
  // As the naive twin: loads below 1e-12 of the largest dropped (and zeros).
  for (int i : touched) {
    const double v = sum[std::size_t(i)];
    if (v != 0.0 && std::abs(v) >= 1e-12 * peak_load) load.emplace_back(i, v);
  }
  return load;
}

SparseLoad Mesh2D::gaussian_load_quadrature_naive(const Vec2& x, double rl) const {
  // (2.65) with psi = 2/(pi r_L^2) exp(-2 r^2 / r_L^2), per watt.
  const double reach = 4.0 * rl, peak = 2.0 / (std::numbers::pi * rl * rl);
  auto psi = [&](const Vec2& q) { return peak * std::exp(-2.0 * (q - x).squaredNorm() / (rl * rl)); };
  const auto& bary = kDunavant7;
  const auto& wt = kDunavant7Weight;
  const auto& gp = kGauss4;
  const auto& gw = kGauss4Weight;
  std::vector<int> near;
  cells_near(x, reach, &near);
  SparseLoad load;
  for (int c : near) {
    const Cell& e = cells_[std::size_t(c)];
    // Skip a cell whose nearest point is beyond the reach (the square's corners).
    if (squared_distance_to_box(nodes_, e, x) > reach * reach) continue;
    if (e.size() == 3) {
      const Vec2 &p0 = nodes_[std::size_t(e.node[0])], &p1 = nodes_[std::size_t(e.node[1])], &p2 = nodes_[std::size_t(e.node[2])];
      const double area = 0.5 * cross(p1 - p0, p2 - p0);
      double f[3] = {0, 0, 0};
      for (int q = 0; q < 7; ++q) {
        const Vec2 xq = bary[q][0] * p0 + bary[q][1] * p1 + bary[q][2] * p2;
        const double v = wt[q] * area * psi(xq);
        for (int a = 0; a < 3; ++a) f[a] += v * bary[q][a];
      }
      for (int a = 0; a < 3; ++a) load.emplace_back(e.node[a], f[a]);
    } else {
      double f[4] = {0, 0, 0, 0};
      for (int qi = 0; qi < 4; ++qi)
        for (int qj = 0; qj < 4; ++qj) {
          const QuadMap m = quad_map(nodes_, e, gp[qi], gp[qj]);
          const double v = gw[qi] * gw[qj] * m.det * psi(m.x);
          for (int a = 0; a < 4; ++a) f[a] += v * m.n[a];
        }
      for (int a = 0; a < 4; ++a) load.emplace_back(e.node[a], f[a]);
    }
  }
  load = merged(std::move(load));
  // Loads below 1e-12 of the largest (the Gaussian's tail beyond ~3.7 r_L) are
  // dropped: they change no field by more than that, and every consumer
  // (a modal transform, a right-hand side) pays per entry.
  double peak_load = 0.0;
  for (const auto& e : load) peak_load = std::max(peak_load, std::abs(e.second));
  std::erase_if(load, [&](const auto& e) { return std::abs(e.second) < 1e-12 * peak_load; });
  return load;
}

SparseLoad Mesh2D::gaussian_load_partition(const Vec2& x, double rl) const {
  // (2.66)-(2.67) on any mesh: f_i proportional to psi(x_i) integral(N_i),
  // normalised to the power (one watt): on a uniform grid the seed's rule.
  const double reach = 4.0 * rl;
  std::vector<int> near;
  cells_near(x, reach, &near);
  SparseLoad load;
  for (int c : near)
    for (int a = 0; a < cells_[std::size_t(c)].size(); ++a) load.emplace_back(cells_[std::size_t(c)].node[a], 0.0);
  load = [&] {
    std::sort(load.begin(), load.end());
    load.erase(std::unique(load.begin(), load.end(), [](auto& l, auto& r) { return l.first == r.first; }), load.end());
    return load;
  }();
  double total = 0.0;
  for (auto& [i, v] : load) {
    const double d2 = (nodes_[std::size_t(i)] - x).squaredNorm();
    v = d2 > reach * reach ? 0.0 : std::exp(-2.0 * d2 / (rl * rl)) * weights_[std::size_t(i)];
    total += v;
  }
  if (total > 0.0)
    for (auto& [i, v] : load) v /= total;
  std::erase_if(load, [](const auto& e) { return e.second == 0.0; });
  return load;
}

void Mesh2D::recovery_operators(Eigen::SparseMatrix<double>* gx, Eigen::SparseMatrix<double>* gy) const {
  std::vector<double> weight(nodes_.size(), 0.0);
  Triplets tx, ty;
  static const double corner[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  for (const Cell& e : cells_) {
    const double area = 0.5 * signed_area2(nodes_, e);
    for (int a = 0; a < e.size(); ++a) {
      Vec2 gr[4];
      if (e.size() == 3) {
        triangle_gradients(nodes_[std::size_t(e.node[0])], nodes_[std::size_t(e.node[1])], nodes_[std::size_t(e.node[2])], gr);
      } else {
        const QuadMap q = quad_map(nodes_, e, corner[a][0], corner[a][1]);
        for (int b = 0; b < 4; ++b) gr[b] = q.grad[b];
      }
      weight[std::size_t(e.node[a])] += area;
      for (int b = 0; b < e.size(); ++b) {
        tx.emplace_back(e.node[a], e.node[b], area * gr[b].x());
        ty.emplace_back(e.node[a], e.node[b], area * gr[b].y());
      }
    }
  }
  for (auto* t : {&tx, &ty})
    for (auto& tr : *t) tr = Eigen::Triplet<double>(tr.row(), tr.col(), tr.value() / weight[std::size_t(tr.row())]);
  const int n = int(nodes_.size());
  gx->resize(n, n);
  gy->resize(n, n);
  gx->setFromTriplets(tx.begin(), tx.end());
  gy->setFromTriplets(ty.begin(), ty.end());
}

// ---------------------------------------------------------------------------
// Gmsh reader

namespace {

class LineReader {
 public:
  LineReader(std::istream& in, std::string file) : in_(in), file_(std::move(file)) {}
  // Throws (with file and line) on a line no Gmsh file has: a carriage
  // return inside it (CR-only line endings), a NUL byte, over 1 MB.
  bool next(std::string* line) {
    if (!std::getline(in_, *line)) return false;
    ++number_;
    if (!line->empty() && line->back() == '\r') line->pop_back();
    if (line->find('\r') != std::string::npos)
      throw std::runtime_error(here("a carriage return inside a line (CR-only line endings?): save the file "
                                    "with LF or CRLF line endings"));
    if (line->find('\0') != std::string::npos) throw std::runtime_error(here("a NUL byte: not a text mesh file"));
    if (line->size() > (1u << 20)) throw std::runtime_error(here("a line of over 1 MB: not a Gmsh mesh file"));
    return true;
  }
  int number() const { return number_; }
  std::string at(int line, const std::string& reason) const { return fmt::format("{}:{}: {}", file_, line, reason); }
  std::string here(const std::string& reason) const { return at(number_, reason); }

 private:
  std::istream& in_;
  std::string file_;
  int number_ = 0;
};

// Parses whitespace-separated numbers of a line; false on any other token.
template <class T>
bool parse_numbers(const std::string& line, std::vector<T>* out) {
  out->clear();
  std::istringstream s(line);
  std::string token;
  while (s >> token) {
    char* end = nullptr;
    errno = 0;
    if constexpr (std::is_same_v<T, double>) {
      const double v = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || errno == ERANGE) return false;
      out->push_back(v);
    } else {
      const long long v = std::strtoll(token.c_str(), &end, 10);
      if (end == token.c_str() || *end != '\0' || errno == ERANGE) return false;
      out->push_back(T(v));
    }
  }
  return true;
}

// At most 40 printable characters of an input line, for a message.
std::string quoted(const std::string& text) {
  std::string out;
  for (char c : text.substr(0, 40)) out += (c >= 32 && c < 127) ? c : '?';
  return "\"" + out + (text.size() > 40 ? "...\"" : "\"");
}

const char* element_name(long type) {
  switch (type) {
    case 1: return "2-node line";
    case 2: return "3-node triangle";
    case 3: return "4-node quadrilateral";
    case 4: return "4-node tetrahedron";
    case 5: return "8-node hexahedron";
    case 6: return "6-node prism";
    case 7: return "5-node pyramid";
    case 8: return "3-node second-order line";
    case 9: return "6-node second-order triangle";
    case 10: return "9-node second-order quadrilateral";
    case 15: return "1-node point";
    case 16: return "8-node second-order quadrilateral";
    default: return nullptr;
  }
}

int element_nodes(long type) {
  static const int n[] = {0, 2, 3, 4, 4, 8, 6, 5, 3, 6, 9, 10, 27, 18, 14, 1, 8};
  return type >= 1 && type <= 16 ? n[type] : -1;
}

struct RawElement {
  long tag;
  int line;
  std::vector<long> nodes;
};

}  // namespace

namespace {
bool read_gmsh_lines(const std::string& path, double scale, Mesh2D* mesh, std::string* error);
}  // namespace

bool read_gmsh(const std::string& path, double scale, Mesh2D* mesh, std::string* error) {
  try {
    return read_gmsh_lines(path, scale, mesh, error);
  } catch (const std::runtime_error& e) {  // LineReader: a line no Gmsh file has
    *error = e.what();
    return false;
  }
}

namespace {
bool read_gmsh_lines(const std::string& path, double scale, Mesh2D* mesh, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = fmt::format("{}: cannot open the mesh file", path);
    return false;
  }
  if (!(scale > 0.0 && std::isfinite(scale))) {
    *error = fmt::format("{}: the mesh scale must be a finite number > 0", path);
    return false;
  }
  LineReader r(in, path);
  std::string line;
  int version = 0;  // 2 or 4
  std::unordered_map<long, int> node_index;
  std::vector<Vec2> nodes;
  std::vector<RawElement> elements;
  bool have_nodes = false, have_elements = false;
  std::vector<double> d;
  std::vector<long> l;
  auto fail = [&](const std::string& reason) {
    *error = r.here(reason);
    return false;
  };
  auto expect_line = [&](const char* what) {
    if (!r.next(&line)) {
      *error = r.at(r.number() + 1, fmt::format("the file ends where {} was expected", what));
      return false;
    }
    return true;
  };
  auto add_node = [&](long tag, double x, double y, double z) {
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
      return fail(fmt::format("node {} has a coordinate that is not a finite number", tag));
    if (std::abs(z) > 1e-12 * std::max({1.0, std::abs(x), std::abs(y)}))
      return fail(fmt::format("node {} has z = {}: only plane meshes (z = 0) are allowed", tag, z));
    if (!node_index.emplace(tag, int(nodes.size())).second) return fail(fmt::format("node tag {} appears twice", tag));
    nodes.emplace_back(x * scale, y * scale);
    return true;
  };
  std::unordered_set<long> element_tags;
  std::vector<RawElement> skipped;  // lines and points: their nodes must exist too
  auto add_element = [&](long tag, long type, std::vector<long> ids) {
    const char* name = element_name(type);
    if (!name) return fail(fmt::format("element {} has the unknown element type {}", tag, type));
    if (tag < 1) return fail(fmt::format("the element tag {} is not >= 1", tag));
    if (!element_tags.insert(tag).second) return fail(fmt::format("element tag {} appears twice", tag));
    if (type == 1 || type == 8 || type == 15) {  // lines and points: the boundary is derived
      skipped.push_back({tag, r.number(), std::move(ids)});
      return true;
    }
    if (type != 2 && type != 3)
      return fail(fmt::format("element {} is a {} (type {}): only 3-node triangles (2) and 4-node "
                              "quadrilaterals (3) are supported", tag, name, type));
    elements.push_back({tag, r.number(), std::move(ids)});
    return true;
  };
  while (r.next(&line)) {
    if (line.empty()) continue;
    if (line[0] != '$') return fail(fmt::format("expected a section header ($Name), found {}", quoted(line)));
    const std::string section = line.substr(1);
    if (section.empty() || section.size() > 64 ||
        !std::all_of(section.begin(), section.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }))
      return fail(fmt::format("expected a section header ($Name), found {}", quoted(line)));
    if (section == "MeshFormat") {
      if (!expect_line("the format line \"version file-type data-size\"")) return false;
      if (!parse_numbers(line, &d) || d.size() != 3) return fail("the format line must be \"version file-type data-size\"");
      if (d[1] != 0) return fail("a binary mesh file (file-type 1): save it as ASCII (gmsh -format msh22 or msh41, no -bin)");
      if (d[0] >= 2.0 && d[0] < 3.0) version = 2;
      else if (d[0] == 4.1) version = 4;
      else return fail(fmt::format("MSH version {} is not supported: 2.2 or 4.1 (gmsh -format msh22 or msh41)", d[0]));
      if (d[2] != 8) return fail(fmt::format("data-size {} is not supported: 8", d[2]));
      if (!expect_line("$EndMeshFormat")) return false;
      if (line != "$EndMeshFormat") return fail("expected $EndMeshFormat");
    } else if (section == "Nodes") {
      if (version == 0) return fail("$Nodes before $MeshFormat");
      if (!expect_line("the node count")) return false;
      if (!parse_numbers(line, &l) || l.empty()) return fail("expected the node count");
      if ((version == 2 && l[0] == 0) || (version == 4 && l.size() > 1 && l[1] == 0))
        return fail("the $Nodes section is empty: the mesh has no nodes");
      if (version == 2) {
        if (l.size() != 1 || l[0] < 0) return fail("expected one node count >= 0");
        const long count = l[0];
        for (long k = 0; k < count; ++k) {
          if (!expect_line("a node line \"tag x y z\"")) return false;
          if (line[0] == '$') return fail(fmt::format("the $Nodes section lists {} nodes where its count says {}", k, count));
          if (!parse_numbers(line, &d) || d.size() != 4) return fail("a node line must be \"tag x y z\" (numbers)");
          if (!(d[0] >= 1 && d[0] <= 9.2e18 && d[0] == std::floor(d[0])))
            return fail(fmt::format("the node tag {} is not a whole number >= 1", d[0]));
          if (!add_node(long(d[0]), d[1], d[2], d[3])) return false;
        }
      } else {
        if (l.size() != 4 || l[0] < 0 || l[1] < 0) return fail("expected \"numEntityBlocks numNodes minNodeTag maxNodeTag\"");
        const long blocks = l[0], total = l[1], min_tag = l[2], max_tag = l[3];
        const int header_line = r.number();
        for (long b = 0; b < blocks; ++b) {
          if (!expect_line("a node block header")) return false;
          if (!parse_numbers(line, &l) || l.size() != 4 || l[3] < 0)
            return fail("expected a node block header \"entityDim entityTag parametric numNodesInBlock\"");
          const long dim = l[0], parametric = l[2], count = l[3];
          std::vector<long> tags;
          for (long k = 0; k < count; ++k) {
            if (!expect_line("a node tag")) return false;
            std::vector<long> t;
            if (!parse_numbers(line, &t) || t.size() != 1) return fail("expected one node tag");
            if (t[0] < 1) return fail(fmt::format("the node tag {} is not >= 1", t[0]));
            tags.push_back(t[0]);
          }
          const std::size_t want = 3 + std::size_t(parametric ? std::max(0L, dim) : 0);
          for (long k = 0; k < count; ++k) {
            if (!expect_line("node coordinates \"x y z\"")) return false;
            if (!parse_numbers(line, &d) || d.size() != want) return fail(fmt::format("expected {} numbers (x y z{})", want, want > 3 ? " and parametric coordinates" : ""));
            if (!add_node(tags[std::size_t(k)], d[0], d[1], d[2])) return false;
          }
        }
        if (long(nodes.size()) != total) return fail(fmt::format("the $Nodes header says {} nodes, its blocks hold {}", total, nodes.size()));
        long lo = std::numeric_limits<long>::max(), hi = 0;
        for (const auto& [tag, index] : node_index) {
          lo = std::min(lo, tag);
          hi = std::max(hi, tag);
        }
        if (total > 0 && (lo != min_tag || hi != max_tag)) {
          *error = r.at(header_line, fmt::format("the $Nodes header says tags {}..{}, the nodes have {}..{}", min_tag, max_tag, lo, hi));
          return false;
        }
      }
      if (!expect_line("$EndNodes")) return false;
      if (line != "$EndNodes") return fail("expected $EndNodes (more nodes than the count says?)");
      have_nodes = true;
    } else if (section == "Elements") {
      if (!have_nodes) return fail("$Elements before $Nodes");
      if (!expect_line("the element count")) return false;
      if (!parse_numbers(line, &l) || l.empty()) return fail("expected the element count");
      if (version == 2) {
        if (l.size() != 1 || l[0] < 0) return fail("expected one element count >= 0");
        const long count = l[0];
        for (long k = 0; k < count; ++k) {
          if (!expect_line("an element line")) return false;
          if (line[0] == '$') return fail(fmt::format("the $Elements section lists {} elements where its count says {}", k, count));
          if (!parse_numbers(line, &l) || l.size() < 3) return fail("an element line must be \"tag type ntags tags... nodes...\" (integers)");
          const long tag = l[0], type = l[1], ntags = l[2];
          const int n = element_nodes(type);
          if (n < 0) return fail(fmt::format("element {} has the unknown element type {}", tag, type));
          if (ntags < 0 || long(l.size()) != 3 + ntags + n)
            return fail(fmt::format("element {} ({}) must list {} nodes after its {} tags", tag, element_name(type), n, ntags));
          if (!add_element(tag, type, std::vector<long>(l.begin() + 3 + ntags, l.end()))) return false;
        }
      } else {
        if (l.size() != 4 || l[0] < 0 || l[1] < 0)
          return fail("expected \"numEntityBlocks numElements minElementTag maxElementTag\"");
        const long blocks = l[0], declared = l[1], min_tag = l[2], max_tag = l[3];
        const int header_line = r.number();
        long listed = 0, lo = std::numeric_limits<long>::max(), hi = std::numeric_limits<long>::min();
        for (long b = 0; b < blocks; ++b) {
          if (!expect_line("an element block header")) return false;
          if (!parse_numbers(line, &l) || l.size() != 4 || l[3] < 0)
            return fail("expected an element block header \"entityDim entityTag elementType numElementsInBlock\"");
          const long type = l[2], count = l[3];
          const int n = element_nodes(type);
          if (n < 0) return fail(fmt::format("element block of the unknown element type {}", type));
          for (long k = 0; k < count; ++k) {
            if (!expect_line("an element line \"tag nodes...\"")) return false;
            if (!parse_numbers(line, &l) || long(l.size()) != 1 + n)
              return fail(fmt::format("a {} line must be its tag and {} node tags (integers)", element_name(type), n));
            ++listed;
            lo = std::min(lo, l[0]);
            hi = std::max(hi, l[0]);
            if (!add_element(l[0], type, std::vector<long>(l.begin() + 1, l.end()))) return false;
          }
        }
        if (listed != declared || (listed > 0 && (lo != min_tag || hi != max_tag))) {
          *error = r.at(header_line, fmt::format("the $Elements header says {} elements with tags {}..{}; its blocks hold {} "
                                                 "with tags {}..{}", declared, min_tag, max_tag, listed,
                                                 listed ? lo : 0, listed ? hi : 0));
          return false;
        }
      }
      if (!expect_line("$EndElements")) return false;
      if (line != "$EndElements") return fail("expected $EndElements (more elements than the count says?)");
      have_elements = true;
    } else {
      // Any other section ($PhysicalNames, $Entities, $NodeData, ...) is skipped.
      const std::string end = "$End" + section;
      const int start = r.number();
      bool closed = false;
      while (r.next(&line))
        if (line == end) {
          closed = true;
          break;
        }
      if (!closed) {
        *error = r.at(start, fmt::format("section ${} is not closed by {}", section, end));
        return false;
      }
    }
  }
  if (version == 0) return fail("no $MeshFormat section: not a Gmsh mesh file");
  if (!have_nodes || !have_elements) return fail(fmt::format("the file has no ${} section", have_nodes ? "Elements" : "Nodes"));
  for (const RawElement& e : skipped)
    for (long id : e.nodes)
      if (node_index.find(id) == node_index.end()) {
        *error = r.at(e.line, fmt::format("element {} references node {}, which $Nodes does not list", e.tag, id));
        return false;
      }
  std::vector<Cell> cells;
  for (const RawElement& e : elements) {
    Cell c;
    for (std::size_t a = 0; a < e.nodes.size(); ++a) {
      const auto it = node_index.find(e.nodes[a]);
      if (it == node_index.end()) {
        *error = r.at(e.line, fmt::format("element {} references node {}, which $Nodes does not list", e.tag, e.nodes[a]));
        return false;
      }
      c.node[a] = it->second;
    }
    cells.push_back(c);
  }
  if (cells.empty()) return fail("the mesh has no triangles (type 2) or quadrilaterals (type 3)");
  int bad = -1;
  std::string reason;
  if (!Mesh2D::Create(std::move(nodes), std::move(cells), mesh, &reason, &bad)) {
    if (bad >= 0) {
      const RawElement& e = elements[std::size_t(bad)];
      const std::string text = reason.substr(reason.find(": ") + 2);
      *error = r.at(e.line, fmt::format("element {}: {}", e.tag, text));
    } else {
      *error = fmt::format("{}: {}", path, reason);
    }
    return false;
  }
  return true;
}
}  // namespace

}  // namespace marangoni::solvers

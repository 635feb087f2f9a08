// The FE model's local forecast (MeshFeForecastKind::kLocal). By linearity
// (§3.2) a candidate's field at horizon step k is the free response of the
// current FE state plus the response from rest to its own load:
//   free part: the FE state sampled on a lattice around the droplet (oddly
//     reflected across a Dirichlet wall) and propagated exactly by the heat
//     equation of the plane (HeatWindow), built once per forecast (at
//     Horizon::focus, or at the first probe); a probe beyond its edge is 0
//     where the far-field bound says the FE state near it is too small to
//     matter (FreePart::far_free), else goes to the window of its cell on a
//     grid (built on first use); a probe no window trusts (near a Robin wall,
//     or past the windows' cap) reads the CHOLMOD free response, stepped once
//     per forecast when first needed. The forecasts made from one state share
//     their free part (FreePart, LocalForecastPool::share), and their batches
//     can leave it out (Forecast::begin_own: the MPC's blocks add it once);
//   own part: the beam's closed form for the horizon's piecewise-constant
//     power (kernels::beam_schedule_field), exact in time, with the image of a
//     laser near the wall across the wall's tangent.
// Over the seed's 1 s horizon heat spreads sqrt(4 alpha T) = 0.76 mm; the
// windows' bounds (heat_window.h) say where that leaves the omitted field
// below the tolerance. tests/local_forecast_test.cc compares the whole
// forecast with the CHOLMOD one on the dish and both with the pulse sum.
#include "internal/local_forecast.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <span>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/solvers/heat_window.h"
#include "marangoni/solvers/mesh_fe_model.h"

namespace marangoni::solvers::internal {
namespace {

using Segment = std::array<Vec2, 2>;

// The nearest point to x on any of the segments (x itself when there are none).
Vec2 nearest_point(std::span<const Segment> segments, const Vec2& x) {
  double best = std::numeric_limits<double>::infinity();
  Vec2 point = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  for (const auto& [a, b] : segments) {
    const Vec2 ab = b - a;
    const double t = std::clamp((x - a).dot(ab) / std::max(ab.squaredNorm(), 1e-300), 0.0, 1.0);
    const Vec2 q = a + t * ab;
    if ((x - q).squaredNorm() < best) {
      best = (x - q).squaredNorm();
      point = q;
    }
  }
  return point;
}

// The mesh's wall as segments, those within `half` (in each axis) of centre,
// or all (half = infinity).
std::vector<Segment> wall_segments(const Mesh2D& mesh, const Vec2& centre, double half) {
  std::vector<Segment> out;
  for (const auto& e : mesh.boundary_edges()) {
    const Vec2 a = mesh.nodes()[std::size_t(e[0])], b = mesh.nodes()[std::size_t(e[1])];
    const Vec2 lo = a.cwiseMin(b) - centre, hi = a.cwiseMax(b) - centre;
    if (hi.x() >= -half && lo.x() <= half && hi.y() >= -half && lo.y() <= half) out.push_back({a, b});
  }
  return out;
}

// A window's nodes are nodes of the lattice of spacing h through the origin,
// (I h, J h). What the FE state contributes to one is fixed by the mesh: at
// most four free nodes' values times weights (P1 at the node inside the mesh;
// outside a Dirichlet wall minus P1 at its mirror point across the nearest
// wall point; outside any other wall nothing), and outside, that wall point.
// Cached per model by tiles of kTile x kTile nodes on first use: a window
// samples ~10^4 nodes, each a point location of ~0.2 us, the same nodes
// solve after solve as the droplet moves.
struct LatticeNode {
  std::array<int, 4> free = {-1, -1, -1, -1};
  std::array<double, 4> weight = {};
  Vec2 wall = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  bool inside = false;
};
inline constexpr long kTile = 16;
struct LatticeTile {
  std::array<LatticeNode, std::size_t(kTile * kTile)> node;
};

// The nearest wall points of a tile's nodes need only the segments within
// d0 + 2 r of the tile's centre (d0: the nearest segment's distance from
// the centre, r: the tile's half-diagonal), by the triangle inequality.
std::unique_ptr<LatticeTile> make_tile(const MeshSpace& space, bool dirichlet, std::span<const Segment> walls,
                                       double h, long ti, long tj) {
  auto tile = std::make_unique<LatticeTile>();
  const Mesh2D& mesh = space.mesh();
  auto p1 = [&](const Vec2& x, double sign, LatticeNode* out) {
    CellPoint cp;
    if (!mesh.locate(x, &cp)) return false;
    for (int a = 0; a < cp.count; ++a) {
      out->free[std::size_t(a)] = space.free_of(std::size_t(cp.node[std::size_t(a)]));
      out->weight[std::size_t(a)] = out->free[std::size_t(a)] >= 0 ? sign * cp.shape[std::size_t(a)] : 0.0;
    }
    return true;
  };
  const Vec2 centre = h * Vec2(double(ti * kTile) + 0.5 * double(kTile - 1), double(tj * kTile) + 0.5 * double(kTile - 1));
  const double r = std::sqrt(0.5) * h * double(kTile - 1);
  std::vector<Segment> near;
  bool near_made = false;
  for (long j = 0; j < kTile; ++j)
    for (long i = 0; i < kTile; ++i) {
      LatticeNode& node = tile->node[std::size_t(j * kTile + i)];
      const Vec2 x = h * Vec2(double(ti * kTile + i), double(tj * kTile + j));
      node.inside = p1(x, 1.0, &node);
      if (node.inside) continue;
      if (!near_made) {
        near_made = true;
        std::vector<double> distance;
        for (const Segment& s : walls) distance.push_back((nearest_point(std::span(&s, 1), centre) - centre).norm());
        const double d0 = distance.empty() ? 0.0 : *std::min_element(distance.begin(), distance.end());
        for (std::size_t e = 0; e < walls.size(); ++e)
          if (distance[e] <= d0 + 2.0 * r) near.push_back(walls[e]);
      }
      node.wall = nearest_point(near, x);
      if (dirichlet && node.wall.allFinite()) p1(2.0 * node.wall - x, -1.0, &node);
    }
  return tile;
}

class FreePart;

// The mesh on a coarse grid of square cells (the far-field bound, LocalForecast::far_free):
// per cell the free nodes of every mesh cell whose bounding box overlaps it
// (so that max |w| over them bounds the P1 field anywhere in the cell), and
// whether a wall edge's bounding box overlaps it.
struct CoarseGrid {
  double size = 0.0;  // m
  Vec2 lower = Vec2::Zero();
  long nx = 0, ny = 0;
  std::vector<std::size_t> offset;  // nx * ny + 1 (CSR)
  std::vector<int> free;
  std::vector<char> wall;
  // The cell range [i0, i1] x [j0, j1] of the box [lo, hi], clamped (empty: i0 > i1).
  void range(const Vec2& lo, const Vec2& hi, long* i0, long* i1, long* j0, long* j1) const {
    auto index = [&](double v, double origin, long n) {
      return std::clamp(long(std::floor((v - origin) / size)), -1L, n);
    };
    *i0 = std::max(0L, index(lo.x(), lower.x(), nx));
    *i1 = std::min(nx - 1, index(hi.x(), lower.x(), nx));
    *j0 = std::max(0L, index(lo.y(), lower.y(), ny));
    *j1 = std::min(ny - 1, index(hi.y(), lower.y(), ny));
  }
};

CoarseGrid make_coarse_grid(const MeshSpace& space, double size) {
  const Mesh2D& mesh = space.mesh();
  CoarseGrid g;
  g.size = size;
  g.lower = mesh.bounding_box().lower;
  const Vec2 extent = mesh.bounding_box().upper - g.lower;
  g.nx = std::max(1L, long(std::ceil(extent.x() / size)));
  g.ny = std::max(1L, long(std::ceil(extent.y() / size)));
  const auto cells = std::size_t(g.nx * g.ny);
  std::vector<std::vector<int>> lists(cells);
  for (const Cell& e : mesh.cells()) {
    Vec2 lo = mesh.nodes()[std::size_t(e.node[0])], hi = lo;
    for (int a = 1; a < e.size(); ++a) {
      lo = lo.cwiseMin(mesh.nodes()[std::size_t(e.node[std::size_t(a)])]);
      hi = hi.cwiseMax(mesh.nodes()[std::size_t(e.node[std::size_t(a)])]);
    }
    long i0, i1, j0, j1;
    g.range(lo, hi, &i0, &i1, &j0, &j1);
    for (long j = j0; j <= j1; ++j)
      for (long i = i0; i <= i1; ++i)
        for (int a = 0; a < e.size(); ++a)
          if (const int f = space.free_of(std::size_t(e.node[std::size_t(a)])); f >= 0)
            lists[std::size_t(j * g.nx + i)].push_back(f);
  }
  g.offset.assign(cells + 1, 0);
  for (std::size_t c = 0; c < cells; ++c) {
    std::sort(lists[c].begin(), lists[c].end());
    lists[c].erase(std::unique(lists[c].begin(), lists[c].end()), lists[c].end());
    g.offset[c + 1] = g.offset[c] + lists[c].size();
  }
  g.free.reserve(g.offset.back());
  for (const auto& l : lists) g.free.insert(g.free.end(), l.begin(), l.end());
  g.wall.assign(cells, 0);
  for (const auto& edge : mesh.boundary_edges()) {
    const Vec2 a = mesh.nodes()[std::size_t(edge[0])], b = mesh.nodes()[std::size_t(edge[1])];
    long i0, i1, j0, j1;
    g.range(a.cwiseMin(b), a.cwiseMax(b), &i0, &i1, &j0, &j1);
    for (long j = j0; j <= j1; ++j)
      for (long i = i0; i <= i1; ++i) g.wall[std::size_t(j * g.nx + i)] = 1;
  }
  return g;
}

}  // namespace
}  // namespace marangoni::solvers::internal

namespace marangoni::solvers {

// What the local forecasts of a model and its clones share: heat windows of
// past forecasts, reused so that a forecast's lattice and fields do not fault
// in fresh pages every solve; the lattice's samples (above); the wall.
struct LocalForecastPool {
  std::mutex mutex;
  std::vector<std::unique_ptr<HeatWindow>> free;
  std::unique_ptr<HeatWindow> take() {
    const std::lock_guard lock(mutex);
    if (free.empty()) return std::make_unique<HeatWindow>();
    auto w = std::move(free.back());
    free.pop_back();
    return w;
  }
  void give(std::unique_ptr<HeatWindow> w) {
    const std::lock_guard lock(mutex);
    if (w && free.size() < 32) free.push_back(std::move(w));
  }
  // Windows of `layout` made, their memory touched, at the first forecast
  // (the controller's warm-up): a fresh window's 5 MB fault in at ~10 ms on a
  // virtual machine (measured), which a solve needing more windows than ever
  // before would pay.
  static constexpr int kReserved = 6;
  void reserve(const HeatWindow::Layout& layout, int count) {
    std::call_once(reserve_once, [&] {
      for (int i = 0; i < count; ++i) {
        auto w = std::make_unique<HeatWindow>();
        w->reserve(layout);
        give(std::move(w));
      }
    });
  }
  std::once_flag reserve_once;

  // The whole wall as segments, once.
  std::span<const internal::Segment> walls(const Mesh2D& mesh) {
    std::call_once(walls_once, [&] {
      walls_ = internal::wall_segments(mesh, Vec2::Zero(), std::numeric_limits<double>::infinity());
    });
    return walls_;
  }

  // The tile (ti, tj) of the lattice of spacing h, made on first use. Tiles
  // of another spacing than the first asked for, or beyond kMaxTiles (~19 MB),
  // are made in *scratch and not kept.
  static constexpr std::size_t kMaxTiles = 1024;
  const internal::LatticeTile& tile(const MeshSpace& space, bool dirichlet, double h, long ti, long tj,
                                    std::unique_ptr<internal::LatticeTile>* scratch) {
    {
      const std::shared_lock lock(tiles_mutex);
      if (h == spacing) {
        if (auto it = tiles.find({ti, tj}); it != tiles.end()) return *it->second;
      }
    }
    auto made = internal::make_tile(space, dirichlet, walls(space.mesh()), h, ti, tj);
    const std::unique_lock lock(tiles_mutex);
    if (spacing == 0.0) spacing = h;
    if (h != spacing || tiles.size() >= kMaxTiles) {
      *scratch = std::move(made);
      return **scratch;
    }
    return *tiles.try_emplace({ti, tj}, std::move(made)).first->second;
  }

  // The coarse grid of the far-field bound, once: cells of 0.5 mm, larger
  // where the mesh's box would need more than 2^20 of them (~16 MB per state
  // for the cells' maxima and decisions).
  const internal::CoarseGrid& coarse(const MeshSpace& space) {
    std::call_once(coarse_once, [&] {
      const Vec2 extent = space.mesh().bounding_box().upper - space.mesh().bounding_box().lower;
      const double size = std::max(0.5e-3, std::sqrt(extent.x() * extent.y() / double(1 << 20)));
      coarse_ = internal::make_coarse_grid(space, size);
    });
    return coarse_;
  }

  // Every tile within `margin` of the mesh's bounding box, made now (the
  // controller's warm-up) rather than by the solves that first reach them.
  void prebuild(const MeshSpace& space, bool dirichlet, double h, double margin) {
    std::call_once(prebuild_once, [&] {
      const Box& box = space.mesh().bounding_box();
      auto tile_of = [&](double v) { return long(std::floor(v / (h * double(internal::kTile)))); };
      const long i0 = tile_of(box.lower.x() - margin), i1 = tile_of(box.upper.x() + margin);
      const long j0 = tile_of(box.lower.y() - margin), j1 = tile_of(box.upper.y() + margin);
      std::unique_ptr<internal::LatticeTile> scratch;
      if ((i1 - i0 + 1) * (j1 - j0 + 1) > long(kMaxTiles)) return;  // (then on first use)
      for (long j = j0; j <= j1; ++j)
        for (long i = i0; i <= i1; ++i) tile(space, dirichlet, h, i, j, &scratch);
    });
  }

  // The free part of a forecast of `model` over `horizon`: the last one made
  // when it matches (the same model, state, steps and focus: the forecasts
  // of one solve), else a new one.
  std::shared_ptr<const internal::FreePart> share(const MeshFeThermalModel& model, const Horizon& horizon);

  std::mutex share_mutex;
  std::weak_ptr<const internal::FreePart> last;

  std::once_flag walls_once, coarse_once, prebuild_once;
  std::vector<internal::Segment> walls_;
  internal::CoarseGrid coarse_;
  std::shared_mutex tiles_mutex;
  double spacing = 0.0;
  std::map<std::pair<long, long>, std::unique_ptr<const internal::LatticeTile>> tiles;
};

}  // namespace marangoni::solvers

namespace marangoni::solvers {

std::string LocalForecastCounters::summary() const {
  const long f = forecasts, st = states, p = probes, b = fallbacks, r = far;
  return fmt::format("{} forecasts of {} states, {:.2f} heat windows per state; of {} probes of the free part {:.3f} "
                     "% 0 by the far-field bound, {:.3f} % on the CHOLMOD free response (no window's bound trusted "
                     "them), in {} states",
                     f, st, st > 0 ? double(windows) / double(st) : 0.0, p, p > 0 ? 100.0 * double(r) / double(p) : 0.0,
                     p > 0 ? 100.0 * double(b) / double(p) : 0.0, exact_forecasts.load());
}

}  // namespace marangoni::solvers

namespace marangoni::solvers::internal {

std::shared_ptr<LocalForecastPool> make_local_pool() { return std::make_shared<LocalForecastPool>(); }

namespace {

// The free part of the forecasts made from one FE state over one horizon's
// steps (the free response does not depend on the candidates' powers): the
// windows, the far-field bound and the CHOLMOD fallback. The forecasts made
// from the same state in a row (the MPC's blocks, transit steps and dark
// forecast, LocalForecastPool::share) share one: its windows are built once.
class FreePart {
 public:
  FreePart(const MeshFeThermalModel& model, const Horizon& horizon)
      : model_(model), state_(model.state().begin(), model.state().end()), step_(horizon.step),
        steps_(std::max(0, horizon.steps)), focus_(horizon.focus) {
    alpha_ = model.liquid().diffusivity();
    for (int k = 0; k <= steps_; ++k) times_.push_back(double(k) * step_);
    duration_ = times_.back();
    for (double w : state_) field_max_ = std::max(field_max_, std::abs(w));
    options_ = model.options().window;
    options_.dirichlet_wall = model.options().wall == WallCondition::kDirichlet;
    if (model.beam().radius > 0.0) options_.feature_length = 0.5 * model.beam().radius;
    layout_ = HeatWindow::layout(alpha_, duration_, step_, options_);
    cell_ = layout_.trusted;
    if (steps_ > 0) model.prepare_step(step_);
    model.local_counters().states++;
    // The far field's grid, once per model: made here, by the first forecast
    // (the controller's warm-up), not inside a solve.
    coarse_ = &model.local_pool().coarse(model.space());
    if (focus_.allFinite()) {
      model.local_pool().reserve(layout_, std::min(options_.windows, LocalForecastPool::kReserved));
      model.local_pool().prebuild(model.space(), model.options().wall == WallCondition::kDirichlet, options_.spacing,
                                  double(layout_.support + 1) * options_.spacing);
    }
    first_ = model.local_pool().take();
    if (focus_.allFinite()) build_window(focus_);
  }
  ~FreePart() {
    LocalForecastPool& pool = model_.local_pool();
    pool.give(std::move(first_));
    for (auto& [cell, w] : more_) pool.give(std::move(w));
  }
  FreePart(const FreePart&) = delete;
  FreePart& operator=(const FreePart&) = delete;

  // Whether a forecast of `model` over `horizon` has this free part: the same
  // model object (its solver, pool and counters), state, steps and focus.
  bool matches(const MeshFeThermalModel& model, const Horizon& horizon) const {
    const auto state = model.state();
    return &model == &model_ && horizon.step == step_ && std::max(0, horizon.steps) == steps_ &&
           (horizon.focus == focus_ || (!horizon.focus.allFinite() && !focus_.allFinite())) &&
           state.size() == state_.size() && std::equal(state.begin(), state.end(), state_.begin());
  }

  // Who answered a probe of the free part.
  enum class Source { kWindow, kFar, kExact };

  // The free part at step k and x: a window's, 0 by the far-field bound, or
  // (no window trusted x) the CHOLMOD free response's.
  Source at(std::size_t k, const Vec2& x, MeshSpace::Stencil* scratch, double* temperature,
            Vec2* gradient) const {
    build_window(x);
    const double tau = times_[k];
    const HeatWindow::Trust trust = first_->check(tau, x, temperature, gradient);  // immutable once built
    if (trust == HeatWindow::Trust::kYes) return Source::kWindow;
    if (!model_.space().mesh().contains(x)) {
      // Outside the domain every FE field is 0 (MeshSpace::stencil): so is the free part.
      *temperature = 0.0;
      *gradient = Vec2::Zero();
      return Source::kWindow;
    }
    // Beside a Dirichlet wall (x is in the domain now).
    if (trust == HeatWindow::Trust::kOutside && first_->probe(tau, x, temperature, gradient, true)) return Source::kWindow;
    if (trust == HeatWindow::Trust::kEdge && x.allFinite()) {
      if (far_free(k, x)) {
        *temperature = 0.0;
        *gradient = Vec2::Zero();
        return Source::kFar;
      }
      // The window of x's cell (a grid of the trusted half-width, so that
      // which window answers does not depend on the order of the probes until
      // the cap is reached: past it, the probes that came first have windows).
      const std::pair<long, long> cell{std::lround(std::floor(x.x() / cell_)), std::lround(std::floor(x.y() / cell_))};
      const HeatWindow* window = nullptr;
      {
        const std::shared_lock lock(mutex_);
        if (auto it = more_.find(cell); it != more_.end()) window = it->second.get();
      }
      if (!window) {
        const std::unique_lock lock(mutex_);
        if (auto it = more_.find(cell); it != more_.end()) {
          window = it->second.get();
        } else if (int(more_.size()) + 1 < options_.windows) {
          auto w = model_.local_pool().take();
          fill(*w, Vec2((double(cell.first) + 0.5) * cell_, (double(cell.second) + 0.5) * cell_));
          model_.local_counters().windows++;
          window = more_.emplace(cell, std::move(w)).first->second.get();
        }
      }
      if (window && window->probe(tau, x, temperature, gradient, true)) return Source::kWindow;
    }
    std::call_once(exact_once_, [&] {
      model_.local_counters().exact_forecasts++;
      const std::size_t n = state_.size();
      exact_.assign(times_.size() * n, 0.0);
      std::copy(state_.begin(), state_.end(), exact_.begin());
      const std::vector<double> zero(n, 0.0);
      for (std::size_t j = 1; j < times_.size(); ++j) {
        std::copy_n(exact_.begin() + std::ptrdiff_t((j - 1) * n), n, exact_.begin() + std::ptrdiff_t(j * n));
        model_.step_columns(step_, std::span(exact_).subspan(j * n, n), zero, 1);
      }
    });
    const std::size_t n = state_.size();
    const std::span<const double> free(exact_.data() + k * n, n);
    const std::vector<double>& zero = zeros();
    model_.probe_pair(free, std::span<const double>(zero.data(), n), x, scratch, temperature, gradient);
    return Source::kExact;
  }

  // The far field. For the heat equation of the plane (inside a Dirichlet
  // wall too, by the maximum principle; across a straight one exactly, by the
  // odd reflection) the free part at x after tau obeys
  //   |w| <= m + max|w| exp(-D^2 / (4 alpha tau)),
  //   |grad w| <= m I(tau) + max|w| (integral of |grad G| beyond D),
  // m the largest |w0| within D of x (beside a Dirichlet wall within 2 D +
  // a cell: the mirror image's neighbourhood), I(tau) = integral of |grad G|
  // = sqrt(pi) / (2 sqrt(alpha tau)). With D the windows' bound distance for
  // half the tolerance and m <= tolerance / 2 max|w| min(1, 1 / (feature_length I)),
  // both stay within the windows' criteria (heat_window.h): the free part is
  // taken as 0 there, without a window (a candidate's droplet forecast to run
  // ahead of the heat). m from the coarse grid's cells, each the largest |w0|
  // of its nodes (made on first use, per state). Not near a Robin wall
  // (its kernel is not bounded by the plane's).
  bool far_free(std::size_t k, const Vec2& x) const {
    const double tau = times_[k];
    if (!(tau > 0.0)) return false;
    std::call_once(far_once_, [&] {
      const std::size_t cells = coarse_->offset.size() - 1;
      cell_max_ = std::make_unique<std::atomic<double>[]>(cells);
      decided_ = std::make_unique<std::atomic<std::uint64_t>[]>(cells);
      far_ = std::make_unique<std::atomic<std::uint64_t>[]>(cells);
      for (std::size_t c = 0; c < cells; ++c) {
        cell_max_[c].store(-1.0, std::memory_order_relaxed);
        decided_[c].store(0, std::memory_order_relaxed);
        far_[c].store(0, std::memory_order_relaxed);
      }
      far_distance_.assign(times_.size(), 0.0);
      far_limit_.assign(times_.size(), -1.0);
      const double tol = 0.5 * options_.tolerance;
      for (std::size_t j = 1; j < times_.size(); ++j) {
        far_distance_[j] = HeatWindow::bound_distance(alpha_, times_[j], tol, options_.feature_length);
        const double whole = heat_kernel_tail(0.0, alpha_, times_[j]).gradient;  // I(tau)
        far_limit_[j] = tol * field_max_ * std::min(1.0, 1.0 / (options_.feature_length * whole));
      }
    });
    // Decided for x's whole coarse cell (its box widened by D), once per
    // cell and step: bit k of decided_ and far_.
    const CoarseGrid& g = *coarse_;
    const Vec2 f = (x - g.lower) / g.size;
    const long ci = long(std::floor(f.x())), cj = long(std::floor(f.y()));
    if (!(ci >= 0 && cj >= 0 && ci < g.nx && cj < g.ny)) return false;
    const auto cell = std::size_t(cj * g.nx + ci);
    const std::uint64_t bit = k < 64 ? std::uint64_t{1} << k : 0;
    if (bit && (decided_[cell].load(std::memory_order_acquire) & bit))
      return (far_[cell].load(std::memory_order_relaxed) & bit) != 0;
    const Vec2 lo = g.lower + g.size * Vec2(double(ci), double(cj)), hi = lo + Vec2::Constant(g.size);
    const double d = far_distance_[k];
    long i0, i1, j0, j1;
    g.range((lo.array() - d).matrix(), (hi.array() + d).matrix(), &i0, &i1, &j0, &j1);
    bool wall = false;
    for (long j = j0; j <= j1 && !wall; ++j)
      for (long i = i0; i <= i1; ++i)
        if (g.wall[std::size_t(j * g.nx + i)]) {
          wall = true;
          break;
        }
    bool far = !wall || model_.options().wall == WallCondition::kDirichlet;
    if (far && wall) {
      const double reach = 2.0 * d + g.size;
      g.range((lo.array() - reach).matrix(), (hi.array() + reach).matrix(), &i0, &i1, &j0, &j1);
    }
    const double limit = far_limit_[k];
    for (long j = j0; j <= j1 && far; ++j)
      for (long i = i0; i <= i1; ++i) {
        const auto c = std::size_t(j * g.nx + i);
        double m = cell_max_[c].load(std::memory_order_relaxed);
        if (m < 0.0) {
          m = 0.0;
          for (std::size_t e = g.offset[c]; e < g.offset[c + 1]; ++e)
            m = std::max(m, std::abs(state_[std::size_t(g.free[e])]));
          cell_max_[c].store(m, std::memory_order_relaxed);
        }
        if (!(m <= limit)) {
          far = false;
          break;
        }
      }
    if (bit) {
      if (far) far_[cell].fetch_or(bit, std::memory_order_relaxed);
      decided_[cell].fetch_or(bit, std::memory_order_release);
    }
    return far;
  }

  // The first window, around `centre`, once (the first caller's centre wins).
  void build_window(const Vec2& centre) const {
    std::call_once(window_once_, [&] {
      fill(*first_, centre);
      model_.local_counters().windows++;
    });
  }

  // Samples the FE state (P1 on the free nodes) around centre. Outside the
  // mesh: at a Dirichlet wall minus the field at the mirror point across the
  // nearest wall point (odd reflection: the free-space evolution then keeps
  // w ~ 0 on the wall, exactly on a straight one), else 0 (the lattice's
  // cached samples, LatticeNode).
  void fill(HeatWindow& window, const Vec2& centre) const {
    const double h = options_.spacing;
    const bool dirichlet = model_.options().wall == WallCondition::kDirichlet;
    LocalForecastPool& pool = model_.local_pool();
    const LatticeTile* tile = nullptr;
    std::unique_ptr<LatticeTile> scratch;
    long at_ti = 0, at_tj = 0;
    window.build(centre, alpha_, duration_, step_, options_, field_max_,
                 [&](const Vec2& p, double* w, Vec2* wall) {
                   // p = (I h, J h) up to rounding.
                   const long i = std::lround(p.x() / h), j = std::lround(p.y() / h);
                   const long ti = i >= 0 ? i / kTile : -((-i - 1) / kTile) - 1;
                   const long tj = j >= 0 ? j / kTile : -((-j - 1) / kTile) - 1;
                   if (!tile || ti != at_ti || tj != at_tj) {
                     tile = &pool.tile(model_.space(), dirichlet, h, ti, tj, &scratch);
                     at_ti = ti;
                     at_tj = tj;
                   }
                   const LatticeNode& node = tile->node[std::size_t((j - tj * kTile) * kTile + (i - ti * kTile))];
                   double v = 0.0;
                   for (std::size_t a = 0; a < 4; ++a)
                     if (node.free[a] >= 0) v += node.weight[a] * state_[std::size_t(node.free[a])];
                   *w = v;
                   if (!node.inside) *wall = node.wall;
                   return node.inside;
                 });
  }

  // A lower bound on the distance from x to the wall, cheap: the first
  // window saw no node outside the domain within its sampled square.
  double wall_distance_at_least(const Vec2& x) const {
    if (first_->size() == 0 || first_->outside_count() > 0) return 0.0;
    const Vec2 r = x - first_->centre();
    return first_->support_half_width() - std::max(std::abs(r.x()), std::abs(r.y()));
  }

  const std::vector<double>& zeros() const {
    std::call_once(zero_once_, [&] { zero_.assign(state_.size(), 0.0); });
    return zero_;
  }

  const MeshFeThermalModel& model() const { return model_; }
  const std::vector<double>& times() const { return times_; }

 private:
  const MeshFeThermalModel& model_;
  std::vector<double> state_;  // the FE state at t0 (free nodes)
  double step_ = 0.0;
  int steps_ = 0;
  Vec2 focus_;
  double alpha_ = 0.0;
  double field_max_ = 0.0;     // max |state|
  HeatWindowOptions options_;
  std::vector<double> times_;  // k h, k = 0..steps
  HeatWindow::Layout layout_;  // every window's (the options and horizon fix it)
  double duration_ = 0.0, cell_ = 0.0;
  mutable std::once_flag window_once_, exact_once_, zero_once_, far_once_;
  const CoarseGrid* coarse_ = nullptr;
  mutable std::unique_ptr<std::atomic<double>[]> cell_max_;  // per coarse cell, -1: not yet
  mutable std::unique_ptr<std::atomic<std::uint64_t>[]> decided_, far_;  // per coarse cell, bit k: step k
  mutable std::vector<double> far_distance_, far_limit_;     // per step: D and m's limit
  std::unique_ptr<HeatWindow> first_;  // from the model's pool; built once (window_once_)
  mutable std::shared_mutex mutex_;  // guards more_
  mutable std::map<std::pair<long, long>, std::unique_ptr<HeatWindow>> more_;
  mutable std::vector<double> exact_, zero_;
};

class LocalForecast final : public Forecast {
 public:
  LocalForecast(const MeshFeThermalModel& model, Horizon horizon)
      : model_(model), horizon_(std::move(horizon)) {
    const LiquidProperties& l = model.liquid();
    constants_.diffusivity = l.diffusivity();
    constants_.heat_capacity = l.heat_capacity();
    constants_.absorption = l.absorption;
    constants_.beam_radius_squared = model.beam().radius * model.beam().radius;
    const double duration = double(std::max(0, horizon_.steps)) * horizon_.step;
    // Images of a laser near the wall (own part): the beam's heat reaches
    // sqrt(s_max / 2) ln-scaled; beyond image_reach_ from the wall its image
    // changes the field by less than 1e-6 of the beam's own.
    const double s_max = 8.0 * constants_.diffusivity * duration + constants_.beam_radius_squared;
    image_reach_ = std::sqrt(0.5 * s_max * std::log(1e6));
    const MeshFeOptions& mo = model.options();
    if (mo.wall == WallCondition::kDirichlet) {
      image_sign_ = -1.0;
    } else {
      // Robin: between insulated (+1) and Dirichlet (-1), by the Biot number
      // at the heat's reach (an approximation; exact at both ends).
      const double biot = mo.wall_heat_transfer * std::sqrt(s_max) / l.conductivity;
      image_sign_ = (1.0 - biot) / (1.0 + biot);
    }
    model.local_counters().forecasts++;
    dark_ = std::all_of(horizon_.power.begin(), horizon_.power.end(), [](double p) { return p == 0.0; });
    free_ = model.local_pool().share(model, horizon_);
  }
  std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                       std::span<const double> power_scale) const override;
  bool has_own_batches() const override { return true; }
  std::unique_ptr<ForecastBatch> begin_own(std::span<const Vec2> laser,
                                           std::span<const double> power_scale) const override;

  // The whole wall as segments (the images of lasers near it).
  std::span<const Segment> all_walls() const { return model_.local_pool().walls(model_.space().mesh()); }

  const MeshFeThermalModel& model_;
  Horizon horizon_;
  kernels::PulseConstants constants_;
  double image_reach_ = 0.0, image_sign_ = -1.0;
  bool dark_ = false;  // no power on the horizon
  std::shared_ptr<const FreePart> free_;
};

class LocalForecastBatch final : public ForecastBatch {
 public:
  // with_free: the free part and the candidates' own; else their own alone.
  LocalForecastBatch(const LocalForecast& f, std::span<const Vec2> laser, std::span<const double> power_scale,
                     bool with_free)
      : f_(f), free_(*f.free_), with_free_(with_free), laser_(laser.begin(), laser.end()),
        scale_(laser.size(), 1.0), image_(laser.size()), image_scale_(laser.size(), 0.0) {
    if (!power_scale.empty()) scale_.assign(power_scale.begin(), power_scale.end());
    // A laser near the wall: its image across the wall's tangent at the
    // nearest point (sign -1 at a Dirichlet wall: exact for a straight one).
    // A laser outside the domain heats only through its beam's tail inside:
    // none at all from 2 r_L beyond the wall.
    const Mesh2D& mesh = f_.model_.space().mesh();
    if (laser_.empty()) return;
    free_.build_window(laser_.front());
    if (f_.dark_) return;  // no own part: no images
    for (std::size_t c = 0; c < laser_.size(); ++c) {
      if (!laser_[c].allFinite() || free_.wall_distance_at_least(laser_[c]) >= f_.image_reach_) continue;
      const Vec2 p = nearest_point(f_.all_walls(), laser_[c]);
      if (!p.allFinite()) continue;  // a mesh without a wall
      const double d = (laser_[c] - p).norm();
      if (!mesh.contains(laser_[c])) {
        if (d >= 2.0 * f_.model_.beam().radius) scale_[c] = 0.0;
        continue;
      }
      if (d >= f_.image_reach_) continue;
      image_[c] = 2.0 * p - laser_[c];
      image_scale_[c] = f_.image_sign_;
    }
  }
  ~LocalForecastBatch() override {
    f_.model_.local_counters().probes += probes_;
    f_.model_.local_counters().fallbacks += fallbacks_;
    f_.model_.local_counters().far += far_;
  }

  void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
               std::span<double> temperature) override {
    k_ = std::clamp(k, 0, std::max(0, f_.horizon_.steps));
    probe(droplet, gradient, temperature);
  }

  void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient, std::span<double> temperature) override {
    const auto k = std::size_t(k_);
    const double elapsed = free_.times()[k];
    for (std::size_t c = 0; c < laser_.size(); ++c) {
      double w = 0.0;
      Vec2 g = Vec2::Zero();
      if (with_free_) {
        ++probes_;
        switch (free_.at(k, droplet[c], &scratch_, &w, &g)) {
          case FreePart::Source::kWindow: break;
          case FreePart::Source::kFar: ++far_; break;
          case FreePart::Source::kExact: ++fallbacks_; break;
        }
      }
      kernels::FieldSample own;
      if (scale_[c] != 0.0) {
        const Vec2 d = droplet[c] - laser_[c];
        own = kernels::beam_schedule_field(f_.constants_, f_.horizon_.power, f_.horizon_.step, elapsed, d.x(), d.y());
        if (image_scale_[c] != 0.0) {
          const Vec2 di = droplet[c] - image_[c];
          const kernels::FieldSample im =
              kernels::beam_schedule_field(f_.constants_, f_.horizon_.power, f_.horizon_.step, elapsed, di.x(), di.y());
          own.temperature += image_scale_[c] * im.temperature;
          own.gradient_x += image_scale_[c] * im.gradient_x;
          own.gradient_y += image_scale_[c] * im.gradient_y;
        }
      }
      temperature[c] = w + scale_[c] * own.temperature;
      gradient[c] = g + scale_[c] * Vec2(own.gradient_x, own.gradient_y);
    }
  }

 private:
  const LocalForecast& f_;
  const FreePart& free_;
  bool with_free_ = true;
  std::vector<Vec2> laser_;
  std::vector<double> scale_;
  std::vector<Vec2> image_;
  std::vector<double> image_scale_;  // 0: no image
  MeshSpace::Stencil scratch_;
  int k_ = 0;
  long probes_ = 0, fallbacks_ = 0, far_ = 0;
};

std::unique_ptr<ForecastBatch> LocalForecast::begin(std::span<const Vec2> laser,
                                                    std::span<const double> power_scale) const {
  return std::make_unique<LocalForecastBatch>(*this, laser, power_scale, true);
}

std::unique_ptr<ForecastBatch> LocalForecast::begin_own(std::span<const Vec2> laser,
                                                        std::span<const double> power_scale) const {
  return std::make_unique<LocalForecastBatch>(*this, laser, power_scale, false);
}

}  // namespace

}  // namespace marangoni::solvers::internal

namespace marangoni::solvers {

std::shared_ptr<const internal::FreePart> LocalForecastPool::share(const MeshFeThermalModel& model,
                                                                  const Horizon& horizon) {
  {
    const std::lock_guard lock(share_mutex);
    if (auto part = last.lock(); part && part->matches(model, horizon)) return part;
  }
  // Made outside the lock (it takes the pool's other locks, and builds a window).
  auto part = std::make_shared<const internal::FreePart>(model, horizon);
  const std::lock_guard lock(share_mutex);
  last = part;
  return part;
}

}  // namespace marangoni::solvers

namespace marangoni::solvers::internal {

std::unique_ptr<Forecast> make_local_forecast(const MeshFeThermalModel& model, const Horizon& horizon) {
  return std::make_unique<LocalForecast>(model, horizon);
}

}  // namespace marangoni::solvers::internal

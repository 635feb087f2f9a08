#include "marangoni/mpc/polyline.h"

#include <algorithm>

namespace marangoni::mpc {

Polyline::Polyline(std::span<const Vec2> points) : points_(points.begin(), points.end()) {
  cumulative_.reserve(points_.size());
  double s = 0.0;
  for (std::size_t i = 0; i < points_.size(); ++i) {
    if (i > 0) s += (points_[i] - points_[i - 1]).norm();
    cumulative_.push_back(s);
  }
}

std::size_t Polyline::segment_of(double s) const {
  // Index i of the segment [i, i+1] containing s (the last one past the end).
  const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), s);
  const std::size_t i = it == cumulative_.begin() ? 0 : std::size_t(it - cumulative_.begin()) - 1;
  return std::min(i, points_.size() - 2);
}

Vec2 Polyline::point_at(double s) const {
  if (points_.size() == 1) return points_.front();
  s = std::clamp(s, 0.0, length());
  const std::size_t i = segment_of(s);
  const double len = cumulative_[i + 1] - cumulative_[i];
  const double u = len > 0.0 ? (s - cumulative_[i]) / len : 0.0;
  return points_[i] + u * (points_[i + 1] - points_[i]);
}

Vec2 Polyline::tangent_at(double s) const {
  if (points_.size() == 1) return Vec2::Zero();
  const std::size_t i = segment_of(std::clamp(s, 0.0, length()));
  const Vec2 d = points_[i + 1] - points_[i];
  const double n = d.norm();
  return n > 0.0 ? Vec2(d / n) : Vec2(Vec2::Zero());
}

}  // namespace marangoni::mpc

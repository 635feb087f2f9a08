// Small helpers shared by the estimators' .cc files (not installed).
#pragma once

#include <cmath>

#include "marangoni/estimation/kalman.h"

namespace marangoni::estimation::internal {

inline bool positive_finite(double x) { return std::isfinite(x) && x > 0.0; }

// diag(v) as a dynamic matrix. Defined in kalman.cc, out of line: inlined,
// GCC 12 warns of an uninitialised SSE load inside Eigen (a false positive).
Matrix diagonal(const Eigen::Vector2d& v);

}  // namespace marangoni::estimation::internal

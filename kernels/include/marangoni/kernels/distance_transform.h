// The exact Euclidean distance transform of a lattice: for every node, the
// squared distance (in lattice units) to the nearest seed node. Felzenszwalb
// and Huttenlocher's lower envelope of parabolas ("Distance Transforms of
// Sampled Functions", Theory of Computing 8, 2012), one pass per column and
// one per row: O(nx ny), against O(nx ny seeds) by brute force (the naive
// twin). The heat window (solvers/heat_window.h) measures the distance of
// its nodes to the wall with it.
#pragma once

#include <cstddef>
#include <limits>
#include <span>

namespace marangoni::kernels {

// Squared distance from every node (i, j), at out[j * nx + i], to the nearest
// node with seed[j * nx + i] != 0 (i along x); kNoSeed where there is none.
inline constexpr double kNoSeed = std::numeric_limits<double>::infinity();
void squared_distance_transform(std::span<const char> seed, int nx, int ny, std::span<double> out);
void squared_distance_transform_naive(std::span<const char> seed, int nx, int ny, std::span<double> out);

}  // namespace marangoni::kernels

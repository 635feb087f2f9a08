// A library of reference paths for test suites and benchmarks of the
// path-following MPC (seed §4.4): S-curves, circles and closed loops, Lissajous
// figure eights, corners, runs along a wall, spirals and random smooth paths.
//
// Every generator places its path in `box` (m), centred, at least kPathMargin
// from the walls (the near-wall class runs kNearWallDistance from them), with
// every arc of radius >= kMinFilletRadius except the sharp corners made so on
// purpose. The sizes are chosen for the seed's dish, x in [0, 16] mm and
// y in [0, 12] mm (scenarios/sec4_4_pulse_sum_mpc.toml), where every path is
// 15 to 40 mm long; in a smaller box a path may not fit (the tests build the
// paths in the dish). The droplet and the laser spot have radii of about 1 mm.
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "marangoni/mpc/reference_path.h"
#include "marangoni/solvers/types.h"

namespace marangoni::mpc {

inline constexpr double kPathMargin = 1.5e-3;       // m, from the box walls
inline constexpr double kNearWallDistance = 2e-3;   // m, of the near-wall class
inline constexpr double kMinFilletRadius = 1.5e-3;  // m, smallest arc radius

struct PathCase {
  std::string name;        // unique within a suite, e.g. "corner_120_fillet_2mm"
  std::string path_class;  // s_curve, circle, closed_loop, lissajous, corner, near_wall, spiral,
                           // random_smooth
  std::vector<Vec2> waypoints;  // m; the last equals the first on closed paths
  double fillet_radius = 0.0;   // m
  // The droplet's start, m: the path's point at s = 0 plus a lateral offset
  // along the left normal there (0 unless a suite sets one).
  Vec2 start = Vec2::Zero();
};

// Two opposite 90 degree bends (left, then right) with 3 mm fillets: 18.4 mm.
PathCase s_curve(const solvers::Box& box);
// A closed circular loop of `radius` (m): the 24-gon circumscribed about the
// circle, filleted at `radius`, so that its sides are used up and the loop is
// the circle itself. s = 0 at the bottom, counter-clockwise. Lengths 2 pi r.
PathCase circle(const solvers::Box& box, double radius = 4e-3);
// The open arc of `sweep_deg` (a multiple of 15, up to 345) of the same
// construction, from the bottom counter-clockwise.
PathCase circle_arc(const solvers::Box& box, double radius = 4e-3, double sweep_deg = 330.0);
// A closed 11 mm x 7 mm rectangle with corners of `corner_radius` (m), s = 0 at
// the middle of the bottom side: L = 36 mm - 8 r + 2 pi r.
PathCase rounded_rectangle(const solvers::Box& box, double corner_radius = 2e-3);
// The closed figure eight x = A sin t, y = B sin 2t (A = 6.5 mm, B = 2.5 mm,
// the lobes' tightest radius A^2 / (8 B) = 2.1 mm) as a 40-gon in t from
// t = pi/2, filleted at kMinFilletRadius. It crosses itself at the centre.
PathCase lissajous(const solvers::Box& box);
// A straight leg, a turn of `turn_deg` (90 to 150, left) and a straight leg,
// the legs as long as the box allows; `fillet` (m) 0 keeps the sharp corner.
PathCase corner(const solvers::Box& box, double turn_deg, double fillet);
// A straight run kNearWallDistance from the bottom wall across the box, then a
// 2 mm filleted left turn up along the right wall, as far from it (a straight
// line alone in the dish would be shorter than 15 mm).
PathCase line_near_wall(const solvers::Box& box);
// The Archimedean spiral r = 2.2 mm + b theta out to 4.4 mm over 1.75 turns
// (its radius of curvature > 2.2 mm), as a polygon every 15 degrees filleted at
// kMinFilletRadius; `inward` runs it from the outside in.
PathCase spiral(const solvers::Box& box, bool inward);
// A random walk of waypoints, steps of 2.5 to 4 mm and turns of at most 60
// degrees (uniform, plus half the turn towards the box's centre), inside the box
// less kPathMargin, filleted at kMinFilletRadius, until the polygon is 20 to
// 35 mm long; walks that leave the box are drawn again. Deterministic for a seed on every standard
// library: std::mt19937_64 and an explicit conversion of its integers to double.
PathCase random_smooth(const solvers::Box& box, std::uint64_t seed);

// The case with its start moved `lateral` (m, left positive) off the path,
// normal to it at s = 0; the name gains "_offset_<lateral in mm>mm".
PathCase with_start_offset(PathCase path_case, double lateral);

// Every class at least once: S-curves, circles and the open arc, the rounded
// rectangle, the Lissajous figure, corners of 90, 120 and 150 degrees sharp and
// with 2 mm fillets, runs along the wall, spirals in and out, three random
// smooth paths from `seed`, and some starts up to 2 mm off the path. The same
// seed gives the same suite.
std::vector<PathCase> path_suite(const solvers::Box& box, std::uint64_t seed);

namespace internal {
// A uniform double in [0, 1) that every standard library draws alike (unlike
// std::uniform_real_distribution): the top 53 bits of the next output, 2^-53 apart.
inline double uniform01(std::mt19937_64& rng) { return double(rng() >> 11) * 0x1.0p-53; }
}  // namespace internal

}  // namespace marangoni::mpc

// What estimation_test and dual_estimation_test share: a portable normal
// generator and a droplet that a laser pushes through a pulse-sum plant.
#pragma once

#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Cholesky>

#include "marangoni/estimation/kalman.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace marangoni::testing {

// Portable standard normals: Box-Muller on mt19937_64 (std::normal_distribution
// differs between standard libraries).
struct Rng {
  explicit Rng(std::uint64_t seed) : engine(seed) {}
  double uniform() { return (double(engine() >> 11) + 0.5) * 0x1p-53; }
  double normal() {
    if (has_spare) {
      has_spare = false;
      return spare;
    }
    const double r = std::sqrt(-2.0 * std::log(uniform())), a = 2.0 * M_PI * uniform();
    spare = r * std::sin(a);
    has_spare = true;
    return r * std::cos(a);
  }
  estimation::Vector normal(const estimation::Matrix& covariance) {
    Eigen::LLT<estimation::Matrix> llt(covariance);
    estimation::Vector z(covariance.rows());
    for (Eigen::Index i = 0; i < z.size(); ++i) z(i) = normal();
    return llt.matrixL() * z;
  }
  std::mt19937_64 engine;
  bool has_spare = false;
  double spare = 0.0;
};

// The plant (Heun steps of 5 ms, Tab. 3.4 droplet, pulse-sum field at 3 mW)
// with the laser kept 2.5 mm behind the droplet, swinging +-40 degrees about
// +x; `pulsed`: on for 4 s, off for 2 s (coasting shows the drag). Sampled at
// the frames t_f = f frame_dt, with a clone of the field at each.
struct PushedRun {
  double frame_dt = 0.125;
  std::vector<double> t;
  std::vector<solvers::DropletState> truth;
  std::vector<Eigen::Vector2d> gradient;  // grad w at the droplet, at t
  std::map<long, std::unique_ptr<solvers::ThermalModel>> field;  // by frame index
};

inline PushedRun pushed_run(double duration, bool pulsed, double frame_dt = 0.125) {
  namespace ms = solvers;
  using Eigen::Vector2d;
  ms::PlantOptions options;
  options.step = 0.005;
  ms::PlantState initial;
  initial.laser_power = 0.003;
  initial.gantry.position = Vector2d(-2.5e-3, 0.0);
  initial.laser_target = initial.gantry.position;
  ms::PulseSumOptions pulse;
  pulse.compression_tolerance = 1e-6;
  ms::Plant plant(options, {}, ms::DropletParameters{},
                  std::make_unique<ms::PulseSumModel>(ms::LiquidProperties{}, ms::LaserBeam{}, pulse),
                  initial);
  PushedRun run;
  run.frame_dt = frame_dt;
  const int per_frame = int(std::lround(frame_dt / options.step));
  const int frames = int(std::lround(duration / frame_dt));
  for (int f = 0; f <= frames; ++f) {
    run.t.push_back(plant.state().time);
    run.truth.push_back(plant.state().droplet);
    run.gradient.push_back(plant.state().gradient);
    run.field[f] = plant.thermal().clone();
    for (int s = 0; s < per_frame; ++s) {
      const double heading = 0.7 * std::sin(0.4 * plant.state().time);
      const double power = !pulsed || std::fmod(plant.state().time, 6.0) < 4.0 ? 0.003 : 0.0;
      const Vector2d target = plant.state().droplet.position -
                              2.5e-3 * Vector2d(std::cos(heading), std::sin(heading));
      plant.step({target, power});
    }
  }
  return run;
}

}  // namespace marangoni::testing

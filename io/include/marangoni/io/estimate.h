// Runs a state estimator of marangoni::estimation over tracked frames and
// lays its record out as the /estimation group of an archive (README
// "Archive schema", `marangoni estimate`). The command line is in
// app/estimate_command.cc; everything it computes is here.
//
// Layout: one row per frame from the first frame with a droplet (the prior
// sits there); 2 x 2 covariances are stored N x 2 x 2 (row-major: [k][i][j]).
// A NaN in /estimation/measured marks a dropped frame; innovation,
// innovation_covariance and nis are NaN where no measurement was used
// (dof = 0: a dropped frame, the prior, or the free-input filter whose
// measurement the gradient takes whole).
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "marangoni/estimation/dual.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/tracked_data.h"

namespace marangoni::io {

enum class EstimatorKind {
  kDroplet,      // estimation::DropletFilter: state and gradient
  kDropletDual,  // estimation::DropletDualEstimator: also p~ = (c/m, b/m), with a thermal model's gradient
  kGantryDual,   // estimation::GantryDualEstimator (Alg. 2): the gantry's state and (c_L/m_L, b_L/m_L)
  kLiquidDual,   // the droplet filter, then estimation::LiquidDualEstimator (Alg. 5) on its gradient
};

// The liquid dual's kept modes (modes_x * modes_y) are capped here: its
// covariance is m x m (8 m^2 bytes) and an update O(m^2) (results/
// estimation_liquid.md: 8.8 ms per 30 ms period at the Tab. 4.5 mesh's
// 2028 modes). 4096 modes: 134 MB and ~35 ms per frame.
inline constexpr std::size_t kMaxLiquidModes = 4096;

struct EstimateOptions {
  EstimatorKind estimator = EstimatorKind::kDroplet;
  estimation::DropletFilterOptions filter;
  estimation::DualMode dual_mode = estimation::DualMode::kJoint;
  // The dual's prior on p~: the scenario's ratios times prior_scale, each with
  // this relative standard deviation (of the scaled value).
  double parameter_relative_sigma = 0.5;
  double prior_scale = 1.0;
  // gantry-dual: GRBL-like reports every round(1 / (report_rate dt)) plant
  // steps, true position + N(0, report_noise^2) per axis, quantised to
  // report_quantum (GantryReportOptions); the filter's measurement noise is
  // sqrt(report_noise^2 + report_quantum^2 / 12).
  double report_rate = 10.0;  // Hz
  double report_noise = 0.0;  // m
  double report_quantum = 1e-6;  // m: 0.001 mm
  std::uint64_t seed = 1;
  // gantry-dual: white force noise per axis, m^2/s^3; < 0: 1e-6 separate
  // (it absorbs the state model's error while p~ is wrong), 1e-8 joint (with
  // 0 the joint EKF committed to its first linearisations on the MPC
  // archive: 35 sigma off, NIS 47; README "marangoni estimate").
  double gantry_acceleration_noise = -1.0;
  // liquid-dual: the lowest modes x modes of the scenario's mesh (fewer where
  // the mesh has fewer), at most kMaxLiquidModes in all.
  std::size_t modes = 32;
  // liquid-dual: white heating-rate noise on the modes, (K m)^2/s
  // (LiquidDualOptions::process_noise). 1e-12: on the 32 x 32 modes of the
  // Tab. 4.5 mesh 1e-9 (the Monte Carlo's, 12 x 9 modes of 1 mm) left a
  // predicted gradient sigma of ~50 K/m, so the measurements taught nothing;
  // 0 was overconfident on the truncated basis (README "marangoni estimate").
  double liquid_process_noise = 1e-12;
};

enum class EstimateOutcome { kOk, kBadInput, kFailure };

// `scenario` gives the droplet's parameters (mass, drag, thermal gain), the
// laser's power when the data only says on/off, and (dual) the thermal model
// driven by the data's laser program; null: Tab. 3.4's droplet and no dual.
// On success fills archive->series (the estimated trajectory at the frames,
// with the data's laser), archive->datasets["estimation/..."] and
// archive->summary; *report gets a few lines for the terminal.
// kBadInput: options or data the estimator refuses (e.g. a rank-deficient
// setup: the free input with explicit Euler); kFailure: a step failed.
EstimateOutcome run_estimate(const TrackedData& frames, const Scenario* scenario, const EstimateOptions& options,
                             Archive* archive, std::string* report, std::string* error);

// gantry-dual (Algorithm 2) over `dense`, every plant step of a simulate/mpc
// archive with gantry dynamics (its laser_position, gantry_velocity and
// gantry_current): advance(dt, current) every step, measure(report) at the
// report rate. Writes /estimation/gantry/* and /summary. kBadInput: no gantry
// currents (all zero: the laser placed instantly), records not every plant
// step, no scenario.
EstimateOutcome run_gantry_estimate(const TrackedData& dense, const Scenario& scenario,
                                    const EstimateOptions& options, Archive* archive, std::string* report,
                                    std::string* error);

// liquid-dual (Algorithm 4 -> 5): run_estimate with the droplet filter on
// `frames` first (its /estimation group), then the modal liquid filter of the
// scenario's mesh driven by `dense`'s laser program (every recorded step,
// split at the frame times), measuring at each frame the droplet filter's
// gradient and its covariance at the droplet estimate. Writes also
// /estimation/liquid/*. kBadInput: more than kMaxLiquidModes modes, records
// without the plant steps (record_every > 1), no scenario.
EstimateOutcome run_liquid_estimate(const TrackedData& frames, const TrackedData& dense, const Scenario& scenario,
                                    const EstimateOptions& options, Archive* archive, std::string* report,
                                    std::string* error);

// The gradient from the measured positions alone, for comparison: at every
// interior frame whose neighbours were seen, the second and first divided
// differences a, v of the positions give g = (m a + drag(v)) / b_D (the
// droplet ODE m dv/dt = b_D g - drag(v) solved for g), K/m; NaN elsewhere.
std::vector<solvers::Vec2> double_differenced_gradient(const TrackedData& frames,
                                                       const solvers::DropletParameters& droplet);

}  // namespace marangoni::io

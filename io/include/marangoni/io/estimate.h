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
};

struct EstimateOptions {
  EstimatorKind estimator = EstimatorKind::kDroplet;
  estimation::DropletFilterOptions filter;
  estimation::DualMode dual_mode = estimation::DualMode::kSeparate;
  // The dual's prior on p~: the scenario's ratios, each with this relative
  // standard deviation.
  double parameter_relative_sigma = 0.5;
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

// The gradient from the measured positions alone, for comparison: at every
// interior frame whose neighbours were seen, the second and first divided
// differences a, v of the positions give g = (m a + drag(v)) / b_D (the
// droplet ODE m dv/dt = b_D g - drag(v) solved for g), K/m; NaN elsewhere.
std::vector<solvers::Vec2> double_differenced_gradient(const TrackedData& frames,
                                                       const solvers::DropletParameters& droplet);

}  // namespace marangoni::io

// The glue of `marangoni identify` (README "marangoni identify"): tracked
// frames and a scenario turned into the identification's experiment, setup
// and guess; the identified values as a TOML snippet ready to paste into a
// scenario, and read back (--validate); the /identification archive group.
#pragma once

#include <string>

#include "marangoni/identification/identification.h"
#include "marangoni/identification/steady_state.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/tracked_data.h"

namespace marangoni::io {

// The frames as the identification sees them: the laser's power from the
// data in watts, or laser_on x max_power (W) for a CSV (p_L = p_L^max, §3.2).
identification::Experiment to_experiment(const TrackedData& frames, double max_power);

// The fixed part from the scenario: [liquid], the droplet's mass and drag law,
// [droplet] integrator, the beam's profile, and the thermal model of
// [thermal] (pulse sum, fe or spectral; the beam radius per simulation). The
// model grid: every frame interval in ceil(interval / [time] step) steps
// (the largest interval decides), so that frames are nodes (3.6)-(3.7).
identification::ModelSetup identification_setup(const Scenario& s, const identification::Experiment& e);

// The guess (Tab. 3.3's role): b_D beta, c_D and r_L of the scenario; bias
// `bias`; z_0^v by a least-squares line through the first `velocity_frames`
// frames with a droplet (the seed's finite difference, less noisy); z_0^x the
// first frame.
identification::ParameterVector identification_guess(const Scenario& s, const identification::Experiment& e,
                                                     double bias, int velocity_frames = 5);

// The identified values a scenario can take (--validate reads them back).
struct IdentifiedValues {
  double absorption = 0.0;    // beta, 1/m ([liquid] absorption)
  double thermal_gain = 0.0;  // b_D, N m/K
  double drag = 0.0;          // c_D
  double radius = 0.0;        // r_L, m (0: absent, the point source)
  double gain() const { return thermal_gain * absorption; }  // beta b_D, N/K
};

// The snippet: [liquid] absorption, [droplet] thermal_gain, drag, position (the
// point mass's start, 3.5) and velocity, [laser] radius, with the estimates'
// intervals and the fit in comments.
std::string identified_toml(const Scenario& s, const identification::IdentificationSummary& summary,
                            const std::string& data_file);
// Reads a snippet (or any scenario-like TOML with those keys). False with
// *error "file:line: key: why" on a missing or non-finite value.
bool read_identified(const std::string& path, IdentifiedValues* values, std::string* error);

// /identification: the frames (t, laser, measured droplet with NaN where
// dropped), the prediction at the estimate, residuals, the estimates with
// standard errors and intervals, covariance, singular values; the summary's
// figures as /summary attributes "identification_*". `group` lets validation
// runs sit beside (e.g. "identification/validation").
void add_identification(const identification::Experiment& e, const identification::IdentificationSummary& s,
                        Archive* archive, const std::string& group = "identification");
void add_validation(const identification::Experiment& e, const identification::ValidationSummary& v,
                    Archive* archive);
void add_steady_state(const identification::SteadyStateSummary& s, Archive* archive);
// The archive's /timeseries: one row per frame, the laser as measured and the
// droplet as predicted (the estimate's point mass).
void identification_series(const identification::Experiment& e, const identification::Prediction& p,
                           Archive* archive);

}  // namespace marangoni::io

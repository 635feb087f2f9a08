// `marangoni ocp SCENARIO`: the minimum-time OCP of seed §4.3 (library
// marangoni::ocp): the §4.4 MPC guess, IPOPT, the re-simulation, an archive.
#include <fmt/format.h>

#include <chrono>
#include <cstdint>
#include <filesystem>

#include "commands.h"
#include "marangoni/io/archive.h"
#include "marangoni/io/scenario.h"
#include "marangoni/ocp/min_time.h"
#include "marangoni/ocp/solve.h"
#include "marangoni/ocp/trajectory.h"

namespace marangoni::app {
namespace {

using solvers::Vec2;
constexpr const char* kWho = "marangoni ocp";

ocp::Problem make_problem(const io::Scenario& s) {
  ocp::Problem p;
  p.liquid = s.liquid;
  p.beam_radius = s.beam.radius;
  p.power = s.ocp.power;
  p.droplet = s.droplet;
  p.gantry = s.gantry;
  p.initial.setZero();
  p.initial.segment<2>(ocp::kDropletPosition) = s.droplet_position;
  p.initial.segment<2>(ocp::kDropletVelocity) = s.droplet_velocity;
  p.initial.segment<2>(ocp::kLaserPosition) =
      s.gantry_position_given ? s.gantry_position : s.droplet_position;
  p.target = s.ocp.target;
  p.final_velocity =
      s.ocp.final_velocity_zero ? ocp::FinalVelocity::kZero : ocp::FinalVelocity::kFree;
  p.domain = s.domain;
  p.scheme = s.ocp.trapezoid ? ocp::Scheme::kTrapezoid : ocp::Scheme::kEuler;
  p.control_weight = s.ocp.control_weight;
  p.velocity_weight = s.ocp.velocity_weight;
  p.max_laser_travel = s.ocp.max_laser_travel;
  p.min_final_time = s.ocp.min_final_time;
  p.max_final_time = s.ocp.max_final_time;
  return p;
}

void add(io::Archive& a, const std::string& name, std::vector<double> values,
         std::vector<std::size_t> shape, const std::string& units) {
  a.datasets[name] = io::Dataset{std::move(shape), std::move(values), units};
}
void add_vec2(io::Archive& a, const std::string& name, const std::vector<Vec2>& v,
              const std::string& units) {
  std::vector<double> flat;
  flat.reserve(2 * v.size());
  for (const Vec2& p : v) flat.insert(flat.end(), {p.x(), p.y()});
  add(a, name, std::move(flat), {v.size(), 2}, units);
}

// The largest relative difference between the analytic Jacobian and its
// central-difference twin (scaled NLP, as ocp_test measures it) near x: at x
// plus a fixed pseudo-random 1 % of each variable's scale, because at the
// solution the droplet starts (and, with a zero final velocity, ends) at
// v_D = 0, where |v| v is only once differentiable and differences lose
// their second-order accuracy.
double derivative_check(const ocp::Transcription& t, const Eigen::VectorXd& solution) {
  const Eigen::VectorXd scale_of = t.variable_scale();
  Eigen::VectorXd x = solution;
  std::uint64_t state = 0x9E3779B97F4A7C15ull;
  for (Eigen::Index i = 1; i < x.size(); ++i) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    const double u = double(state >> 11) / double(1ull << 53) * 2.0 - 1.0;
    x[i] += 0.01 * scale_of[i] * u;
  }
  std::vector<double> a, f;
  std::vector<int> rows, cols;
  t.jacobian_structure(&rows, &cols);
  t.jacobian_values(x, &a);
  t.jacobian_values_finite_difference(x, &f, 1e-5);
  const Eigen::VectorXd xs = t.variable_scale(), gs = t.constraint_scale();
  double scale = 0.0, worst = 0.0;
  for (std::size_t e = 0; e < a.size(); ++e)
    scale = std::max(scale, std::abs(f[e]) * xs[cols[e]] / gs[rows[e]]);
  for (std::size_t e = 0; e < a.size(); ++e) {
    const double ae = a[e] * xs[cols[e]] / gs[rows[e]], fe = f[e] * xs[cols[e]] / gs[rows[e]];
    const double err = std::abs(ae - fe) / std::max({std::abs(ae), std::abs(fe), 1e-8 * scale});
    worst = std::max(worst, err);
  }
  return worst;
}

}  // namespace

int run_ocp(const OcpArgs& args, const std::string& command_line) {
  io::Scenario scenario;
  io::ScenarioError error;
  std::string text;
  if (!io::load_scenario(args.scenario, &scenario, &error, &text)) {
    fmt::print(stderr, "{}: {}\n", kWho, error.what());
    return kExitBadInput;
  }
  if (!scenario.has_ocp) {
    fmt::print(stderr,
               "{}: {}: ocp: the scenario has no [ocp] section (see README \"marangoni ocp\")\n",
               kWho, args.scenario);
    return kExitBadInput;
  }
  const std::string output = args.output.empty()
                                 ? std::filesystem::path(args.scenario).stem().string() + ".h5"
                                 : args.output;
  std::string output_error;
  if (!io::check_output_path(output, io::scenario_inputs(scenario, args.scenario), &output_error)) {
    fmt::print(stderr, "{}: --output {}\n", kWho, output_error);
    return kExitBadInput;
  }
  ocp::Problem problem = make_problem(scenario);
  problem.nodes = std::max(2, scenario.ocp.nodes);
  if (const std::string bad = ocp::validate(problem); !bad.empty()) {
    fmt::print(stderr, "{}: {}: ocp: {}\n", kWho, args.scenario, bad);
    return kExitBadInput;
  }

  // The guess: the §4.4 MPC along the straight line, then inverse dynamics.
  ocp::MpcGuessOptions guess_options;
  guess_options.mpc = io::make_mpc_options(scenario);
  guess_options.step = scenario.ocp.guess_step;
  guess_options.max_duration = scenario.ocp.guess_duration;
  guess_options.arrival_tolerance = scenario.ocp.arrival_tolerance;
  guess_options.nodes = scenario.ocp.nodes;
  if (!args.quiet) fmt::print("guess           the tracking MPC (seed §4.4) to the target...\n");
  const ocp::MpcGuess guess = ocp::mpc_guess(problem, guess_options);
  if (!guess.ok) {
    fmt::print(stderr, "{}: {}: ocp.guess_duration: {}\n", kWho, args.scenario, guess.message);
    return kExitBadInput;
  }
  if (guess.final_time > problem.max_final_time) {
    fmt::print(
        stderr,
        "{}: {}: ocp.max_final_time: = {} s, but the MPC guess needs {:.3f} s to reach the target: "
        "this final time is unreachable from the guess; raise ocp.max_final_time\n",
        kWho, args.scenario, problem.max_final_time, guess.final_time);
    return kExitBadInput;
  }
  if (guess.final_time < problem.min_final_time) {
    fmt::print(stderr, "{}: {}: ocp.min_final_time: = {} s exceeds the MPC guess's {:.3f} s\n",
               kWho, args.scenario, problem.min_final_time, guess.final_time);
    return kExitBadInput;
  }
  problem.nodes = guess.nodes;

  ocp::SolverOptions options;
  options.max_iterations = scenario.ocp.max_iterations;
  options.tolerance = scenario.ocp.tolerance;
  options.constraint_tolerance = scenario.ocp.constraint_tolerance;
  options.mu_init = scenario.ocp.mu_init;
  options.finite_difference_jacobian = args.finite_difference;
  if (!args.quiet)
    fmt::print("IPOPT           N = {}, n_x = {}, {} scheme...\n", problem.nodes,
               ocp::Layout{problem.nodes}.variables(),
               scenario.ocp.trapezoid ? "trapezoid" : "Euler");
  const ocp::SolveSummary solved = ocp::solve(problem, guess.x, options);
  const ocp::Transcription transcription(problem);
  const ocp::Resimulation resim = ocp::resimulate(problem, solved.x, scenario.ocp.substeps);
  const double jacobian_error = derivative_check(transcription, solved.x);
  const ocp::SteadyPushing steady = ocp::steady_pushing_optimum(problem);

  io::Archive archive;
  archive.provenance = io::current_provenance(args.scenario, text, command_line);
  io::TimeSeries& ts = archive.series;
  for (std::size_t i = 0; i < resim.time.size(); ++i) {
    solvers::PlantState st;
    st.time = resim.time[i];
    st.gantry.position = resim.laser_position[i];
    st.gantry.velocity = resim.laser_velocity[i];
    st.gantry.current = resim.current[i];
    st.laser_target = resim.laser_position[i];
    st.laser_power = problem.power;
    st.droplet = {resim.droplet_position[i], resim.droplet_velocity[i]};
    st.temperature = resim.temperature[i];
    st.gradient = resim.gradient[i];
    ts.append(st);
  }
  const ocp::Layout& layout = transcription.layout();
  std::vector<double> node_time;
  std::vector<Vec2> xd, vd, xl, vl, current, gradient;
  for (int k = 0; k <= problem.nodes; ++k) {
    const ocp::State chi = ocp::node_state(solved.x, layout, k);
    node_time.push_back(solved.final_time * k / problem.nodes);
    xd.push_back(chi.segment<2>(ocp::kDropletPosition));
    vd.push_back(chi.segment<2>(ocp::kDropletVelocity));
    xl.push_back(chi.segment<2>(ocp::kLaserPosition));
    vl.push_back(chi.segment<2>(ocp::kLaserVelocity));
    current.push_back(ocp::node_control(solved.x, layout, k));
    gradient.push_back(transcription.gradient_at_node(solved.x, k));
  }
  add(archive, "ocp/time", node_time, {node_time.size()}, "s");
  add_vec2(archive, "ocp/droplet_position", xd, "m");
  add_vec2(archive, "ocp/droplet_velocity", vd, "m/s");
  add_vec2(archive, "ocp/laser_position", xl, "m");
  add_vec2(archive, "ocp/laser_velocity", vl, "m/s");
  add_vec2(archive, "ocp/current", current, "A");
  add_vec2(archive, "ocp/gradient", gradient, "K/m");
  add(archive, "ocp/target", {problem.target.x(), problem.target.y()}, {2}, "m");
  add(archive, "ocp/guess/time", guess.time, {guess.time.size()}, "s");
  add_vec2(archive, "ocp/guess/laser_position", guess.laser, "m");
  add_vec2(archive, "ocp/guess/droplet_position", guess.droplet, "m");
  archive.summary = {
      {"ocp_final_time", solved.final_time},
      {"ocp_nodes", double(problem.nodes)},
      {"ocp_variables", double(layout.variables())},
      {"ocp_time_step", solved.final_time / problem.nodes},
      {"ocp_final_velocity_zero", scenario.ocp.final_velocity_zero ? 1.0 : 0.0},
      {"ocp_trapezoid", scenario.ocp.trapezoid ? 1.0 : 0.0},
      {"ocp_converged", solved.converged() ? 1.0 : 0.0},
      {"ocp_ipopt_status", double(solved.ipopt_status)},
      {"ocp_iterations", double(solved.iterations)},
      {"ocp_euler_stage_final_time", solved.warm_start_final_time},
      {"ocp_warm_start_fallback", solved.warm_start_fallback ? 1.0 : 0.0},
      {"ocp_constraint_violation", solved.constraint_violation},
      {"ocp_jacobian_relative_error", jacobian_error},
      {"ocp_guess_final_time", guess.final_time},
      {"ocp_guess_wall_time", guess.wall_time},
      {"ocp_wall_time", solved.wall_time},
      {"ocp_jacobian_time", solved.jacobian_time},
      {"ocp_resimulated_position_error", resim.final_position_error},
      {"ocp_resimulated_final_speed", resim.final_speed},
      {"ocp_steady_offset", steady.offset},
      {"ocp_steady_speed", steady.speed},
  };
  std::string write_error;
  if (!io::write_archive(output, archive, &write_error)) {
    fmt::print(stderr, "{}: {}\n", kWho, write_error);
    return kExitFailure;
  }
  if (!args.quiet) {
    fmt::print("scenario        {}{}\n", args.scenario,
               scenario.name.empty() ? "" : " (" + scenario.name + ")");
    fmt::print("final velocity  {}\n", scenario.ocp.final_velocity_zero ? "zero" : "free");
    fmt::print("guess (MPC)     T = {:.3f} s in {:.2f} s wall\n", guess.final_time,
               guess.wall_time);
    fmt::print(
        "IPOPT           {} ({}), {} iterations{}, {:.2f} s wall ({:.2f} s in the Jacobian)\n",
        solved.message, ocp::termination_name(solved.termination), solved.iterations,
        solved.warm_start_iterations
            ? fmt::format(" after {} Euler iterations (T = {:.3f} s{})",
                          solved.warm_start_iterations, solved.warm_start_final_time,
                          solved.warm_start_fallback
                              ? ", the second try: Euler from the guess's controls"
                              : "")
            : std::string(),
        solved.wall_time, solved.jacobian_time);
    fmt::print("optimum         T = {:.3f} s, N = {}, n_x = {}, dt = {:.4f} s\n", solved.final_time,
               problem.nodes, layout.variables(), solved.final_time / problem.nodes);
    fmt::print("constraints     max |g| = {:.2e} (m, m/s)\n", solved.constraint_violation);
    fmt::print(
        "derivatives     analytic vs central differences near the optimum: max relative error "
        "{:.2e}\n",
        jacobian_error);
    fmt::print(
        "re-simulated    |x_D(T) - target| = {:.4f} mm, |v_D(T)| = {:.4f} mm/s ({} substeps)\n",
        1e3 * resim.final_position_error, 1e3 * resim.final_speed, scenario.ocp.substeps);
    fmt::print("steady pushing  (31): u* = {:.4f} mm/s at xi* = {:.4f} mm ahead of the spot\n",
               1e3 * steady.speed, 1e3 * steady.offset);
    fmt::print("archive         {}\n", output);
  }
  if (!solved.converged()) {
    fmt::print(stderr,
               "{}: IPOPT did not converge: {} (status {}); the archive holds the last iterate\n",
               kWho, solved.message, solved.ipopt_status);
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace marangoni::app

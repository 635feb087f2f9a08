// Loads a preset through the installed library, runs it for a second and
// checks that the droplet moved away from the fixed laser spot.
#include <cstdio>

#include "marangoni/io/scenario.h"
#include "marangoni/mpc/simulation.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  marangoni::io::Scenario s;
  marangoni::io::ScenarioError e;
  if (!marangoni::io::load_scenario(argv[1], &s, &e)) {
    std::fprintf(stderr, "%s\n", e.what().c_str());
    return 2;
  }
  s.duration = 5.0;
  auto plant = marangoni::io::make_plant(s);
  auto program = marangoni::io::make_program(s);
  marangoni::mpc::SimulationOptions options;
  options.duration = s.duration;
  const auto summary = marangoni::mpc::simulate(plant, *program, options);
  const double moved = (summary.final_position - s.droplet_position).norm();
  std::printf("consumer: %ld steps, droplet moved %.4f mm\n", summary.steps, 1e3 * moved);
  return moved > 1e-5 ? 0 : 1;
}

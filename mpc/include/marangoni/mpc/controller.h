// What closes (or does not close) the loop: anything that, given the plant
// state at t_k, says where the laser should be and how bright at t_k + dt.
#pragma once

#include "marangoni/solvers/plant.h"

namespace marangoni::mpc {

class Controller {
 public:
  virtual ~Controller() = default;
  // The command for time t (the end of the step that starts at state.time).
  virtual solvers::LaserCommand command(double t, const solvers::PlantState& state) = 0;
};

}  // namespace marangoni::mpc

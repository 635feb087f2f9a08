// The local forecast of the FE model on a mesh (MeshFeForecastKind::kLocal,
// solvers/local_forecast.cc).
#pragma once

#include <memory>

#include "marangoni/solvers/thermal_model.h"

namespace marangoni::solvers {
class MeshFeThermalModel;
struct LocalForecastPool;
}

namespace marangoni::solvers::internal {

std::unique_ptr<Forecast> make_local_forecast(const MeshFeThermalModel& model, const Horizon& horizon);
std::shared_ptr<LocalForecastPool> make_local_pool();

}  // namespace marangoni::solvers::internal

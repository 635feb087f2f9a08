// A live loop's record as archive datasets (README "Archive schema", hw/loop,
// hw/frames, hw/cycles): per step the command in force, the gantry's report
// and the lateness; per frame its capture and delivery times, the measurement
// (NaN: dropped), the truth where simulated (NaN on a rig), the estimate and
// its covariance; per solve its launch, due, finish and effect times, whether
// it was in time, the estimate at the launch, the state predicted to the
// effect time and the command.
#pragma once

#include "marangoni/io/archive.h"
#include "marangoni/live/loop.h"

namespace marangoni::live {

// The time series (the truth in the loop, else the model) and the datasets;
// summary keys prefixed as `marangoni gantry run` writes them.
void append_loop_archive(const LiveLoop& loop, const LoopSummary& summary, io::Archive* archive);

}  // namespace marangoni::live

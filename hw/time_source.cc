#include "marangoni/hw/time_source.h"

namespace marangoni::hw {
namespace {

class WallClock final : public TimeSource {
 public:
  Clock::time_point now() const override { return Clock::now(); }
};

}  // namespace

const TimeSource& wall_clock() {
  static const WallClock clock;
  return clock;
}

}  // namespace marangoni::hw

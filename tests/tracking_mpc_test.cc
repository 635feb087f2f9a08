#include "marangoni/mpc/tracking_mpc.h"

#include <gtest/gtest.h>

namespace marangoni::mpc {
namespace {
TEST(TrackingMpc, Placeholder) {}
}  // namespace
}  // namespace marangoni::mpc

// The camera tracker's frame rate (results/hw.md): droplet and laser
// detection on synthetic 640 x 480 and 320 x 240 frames (blur 1.2 px, noise 4).
#include <benchmark/benchmark.h>

#include <vector>

#include "marangoni/hw/tracker.h"

namespace {

using namespace marangoni;

std::vector<hw::Image> frames(int width, int height) {
  std::vector<hw::Image> out;
  for (int i = 0; i < 8; ++i) {  // several inputs: the cache must not flatter
    hw::SceneOptions o;
    o.width = width;
    o.height = height;
    o.seed = std::uint64_t(i + 1);
    out.push_back(hw::render_scene({0.3 * width + 7.3 * i, 0.5 * height}, {0.3 * width + 7.3 * i - 40, 0.5 * height}, o));
  }
  return out;
}

void BM_TrackFrame(benchmark::State& state) {
  const auto f = frames(int(state.range(0)), int(state.range(1)));
  std::size_t i = 0;
  for (auto _ : state) {
    const hw::Image& frame = f[i++ % f.size()];
    benchmark::DoNotOptimize(hw::find_droplet(frame));
    benchmark::DoNotOptimize(hw::find_laser(frame));
  }
  state.counters["fps"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TrackFrame)->Args({640, 480})->Args({320, 240})->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RenderScene(benchmark::State& state) {
  hw::SceneOptions o;
  o.width = int(state.range(0));
  o.height = int(state.range(1));
  for (auto _ : state) benchmark::DoNotOptimize(hw::render_scene({100.0, 100.0}, {60.0, 100.0}, o));
}
BENCHMARK(BM_RenderScene)->Args({640, 480})->Args({320, 240})->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();

// The camera tracker on synthetic frames with known positions, blur and noise.
#include "marangoni/hw/tracker.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>

namespace marangoni::hw {
namespace {

using solvers::Vec2;

TEST(Tracker, DropletAndLaserCentroidsWithinHalfAPixelRms) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> x(60.0, 580.0), y(60.0, 420.0), angle(0.0, 6.283), gap(30.0, 50.0);
  double se_droplet = 0.0, se_laser = 0.0;
  const int frames = 60;
  for (int i = 0; i < frames; ++i) {
    const Vec2 droplet(x(rng), y(rng));
    const double phi = angle(rng), r = gap(rng);  // clear of the disk: it hides the spot
    const Vec2 laser = droplet + r * Vec2(std::cos(phi), std::sin(phi));
    SceneOptions o;
    o.seed = std::uint64_t(i + 1);
    const Image frame = render_scene(droplet, laser, o);
    const Detection d = find_droplet(frame), l = find_laser(frame);
    ASSERT_TRUE(d.found) << i;
    ASSERT_TRUE(l.found) << i;
    se_droplet += (d.pixel - droplet).squaredNorm();
    se_laser += (l.pixel - laser).squaredNorm();
    EXPECT_NEAR(d.area, M_PI * o.radius * o.radius, 0.15 * M_PI * o.radius * o.radius);
  }
  const double rms_droplet = std::sqrt(se_droplet / frames), rms_laser = std::sqrt(se_laser / frames);
  std::printf("[ tracker  ] %d frames 640x480, blur 1.2 px, noise 4 grey levels: droplet %.3f px RMS, laser %.3f px RMS\n",
              frames, rms_droplet, rms_laser);
  EXPECT_LE(rms_droplet, 0.5);
  EXPECT_LE(rms_laser, 0.5);
}

TEST(Tracker, NothingToFindOnAnEmptyDish) {
  SceneOptions o;
  o.radius = 0.0;
  o.draw_laser = false;
  const Image frame = render_scene({100, 100}, {0, 0}, o);
  EXPECT_FALSE(find_droplet(frame).found);
  EXPECT_FALSE(find_laser(frame).found);
}

TEST(Tracker, AffineCalibrationFromReferencePoints) {
  // world = A p + b: 0.05 mm/px, rotated 3 degrees, y flipped, offset.
  const double c = std::cos(0.0523599), s = std::sin(0.0523599);
  Eigen::Matrix2d a;
  a << 0.05 * c, 0.05 * s, 0.05 * s, -0.05 * c;
  const Vec2 b(-12.0, 20.0);
  std::vector<Vec2> px{{10, 10}, {600, 20}, {590, 470}, {20, 460}}, mm;
  for (const Vec2& p : px) mm.push_back(a * p + b);
  Calibration cal;
  std::string error;
  ASSERT_TRUE(Calibration::Fit(px, mm, &cal, &error)) << error;
  EXPECT_LT(cal.rms_residual(), 1e-12);
  EXPECT_LT((cal.to_world({321.5, 77.25}) - (a * Vec2(321.5, 77.25) + b)).norm(), 1e-12);
  EXPECT_FALSE(Calibration::Fit(std::vector<Vec2>{{0, 0}, {1, 1}, {2, 2}}, std::vector<Vec2>{{0, 0}, {1, 1}, {2, 2}}, &cal, &error));
  EXPECT_NE(error.find("collinear"), std::string::npos);
  EXPECT_FALSE(Calibration::Fit(std::vector<Vec2>{{0, 0}, {1, 1}}, std::vector<Vec2>{{0, 0}, {1, 1}}, &cal, &error));
}

TEST(Tracker, ImageFolderSourceWithTimestamps) {
  const auto dir = std::filesystem::temp_directory_path() / ("marangoni_frames_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  std::string error;
  for (int i = 0; i < 5; ++i) {
    SceneOptions o;
    o.seed = std::uint64_t(i + 7);
    const Image f = render_scene({100.0 + 20 * i, 200.0}, {60.0 + 20 * i, 200.0}, o);
    ASSERT_TRUE(write_image((dir / ("frame_" + std::to_string(i) + ".png")).string(), f, &error)) << error;
  }
  auto source = open_frames(dir.string(), 10.0, &error);
  ASSERT_TRUE(source) << error;
  Image f;
  double t;
  int n = 0;
  while (source->read(&f, &t)) {
    EXPECT_DOUBLE_EQ(t, 0.1 * n);
    EXPECT_NEAR(find_droplet(f).pixel.x(), 100.0 + 20 * n, 0.5);
    ++n;
  }
  EXPECT_EQ(n, 5);
  EXPECT_FALSE(open_frames((dir / "missing.avi").string(), 10.0, &error));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace marangoni::hw

// The camera tracker (seed §3.1; the EvoBot tracker's method, DESIGN.md
// "Hardware"): the red droplet (1-decanol with Oil Red O) by an HSV
// threshold, its largest contour and the contour's centroid (image moments);
// the laser spot as the brightest violet blob (405 nm on a colour sensor),
// its intensity-weighted centroid; pixel -> mm by an affine calibration
// fitted to >= 3 reference points. Frames come from a camera device, a video
// file or a folder of images (OpenCV VideoCapture / imread), with timestamps.
// The interface is free of OpenCV types: images are plain BGR byte buffers.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::hw {

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> bgr;  // row-major, 3 bytes per pixel
};

struct TrackerOptions {
  // OpenCV HSV (H in [0, 180)): red wraps around 0.
  int red_hue_below = 10, red_hue_above = 170;
  int red_min_saturation = 90, red_min_value = 50;
  // The laser spot: violet hue and a bright core.
  int violet_hue_low = 125, violet_hue_high = 165;
  int laser_min_value = 200, laser_min_saturation = 40;
  double min_area = 12.0;  // px^2: smaller blobs are noise
};

struct Detection {
  bool found = false;
  solvers::Vec2 pixel = solvers::Vec2::Zero();  // centroid, px (x right, y down)
  double area = 0.0;                            // px^2
};

Detection find_droplet(const Image& frame, const TrackerOptions& options = {});
Detection find_laser(const Image& frame, const TrackerOptions& options = {});

// world = A pixel + b, least squares over >= 3 non-collinear references.
class Calibration {
 public:
  static bool Fit(std::span<const solvers::Vec2> pixels, std::span<const solvers::Vec2> world,
                  Calibration* out, std::string* error);
  solvers::Vec2 to_world(const solvers::Vec2& pixel) const { return a_ * pixel + b_; }
  double rms_residual() const { return rms_; }  // in world units

 private:
  Eigen::Matrix2d a_ = Eigen::Matrix2d::Identity();
  solvers::Vec2 b_ = solvers::Vec2::Zero();
  double rms_ = 0.0;
};

// A camera index ("0"), a device path (/dev/video0), a video file, or a folder
// of images (read in name order at `folder_fps`).
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next frame and its time (s since the source opened); false at the end.
  virtual bool read(Image* frame, double* time) = 0;
};
std::unique_ptr<FrameSource> open_frames(const std::string& source, double folder_fps, std::string* error);
bool write_image(const std::string& path, const Image& image, std::string* error);

// A synthetic frame: the dish background, a violet Gaussian spot at `laser`
// and over it (hiding it where they overlap) a red disk of `radius` px at `droplet` (both sub-pixel, drawn by
// supersampling), then a Gaussian blur of `blur` px and noise of `noise` grey
// levels (seeded): the tracker's test input and the live loop's simulated camera.
struct SceneOptions {
  int width = 640, height = 480;
  double radius = 14.0, laser_sigma = 3.0;
  double blur = 1.2, noise = 4.0;
  std::uint64_t seed = 1;
  bool draw_laser = true;
};
Image render_scene(const solvers::Vec2& droplet, const solvers::Vec2& laser, const SceneOptions& options);

}  // namespace marangoni::hw

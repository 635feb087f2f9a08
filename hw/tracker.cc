#include "marangoni/hw/tracker.h"

#include <Eigen/Dense>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <algorithm>
#include <chrono>
#include <random>

namespace marangoni::hw {
namespace {

cv::Mat wrap(const Image& f) {
  return cv::Mat(f.height, f.width, CV_8UC3, const_cast<std::uint8_t*>(f.bgr.data()));
}

Image unwrap(const cv::Mat& m) {
  Image f;
  cv::Mat bgr;
  if (m.channels() == 1) cv::cvtColor(m, bgr, cv::COLOR_GRAY2BGR);
  else if (m.channels() == 4) cv::cvtColor(m, bgr, cv::COLOR_BGRA2BGR);
  else bgr = m.isContinuous() ? m : m.clone();
  f.width = bgr.cols;
  f.height = bgr.rows;
  f.bgr.assign(bgr.data, bgr.data + std::size_t(bgr.total()) * 3);
  return f;
}

// The largest external contour of `mask` and its centroid by moments.
Detection largest_blob(const cv::Mat& mask, double min_area) {
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  Detection d;
  double best = 0.0;
  for (const auto& c : contours) {
    const double area = cv::contourArea(c);
    if (area < min_area || area <= best) continue;
    // Centroid of the filled blob (pixels of the mask inside the contour).
    cv::Mat filled = cv::Mat::zeros(mask.size(), CV_8U);
    cv::drawContours(filled, std::vector<std::vector<cv::Point>>{c}, 0, cv::Scalar(255), cv::FILLED);
    cv::bitwise_and(filled, mask, filled);
    const cv::Moments m = cv::moments(filled, true);
    if (m.m00 <= 0.0) continue;
    best = area;
    d.found = true;
    d.area = m.m00;
    d.pixel = {m.m10 / m.m00, m.m01 / m.m00};
  }
  return d;
}

}  // namespace

Detection find_droplet(const Image& frame, const TrackerOptions& o) {
  cv::Mat hsv, low, high, mask;
  cv::cvtColor(wrap(frame), hsv, cv::COLOR_BGR2HSV);
  cv::inRange(hsv, cv::Scalar(0, o.red_min_saturation, o.red_min_value), cv::Scalar(o.red_hue_below, 255, 255), low);
  cv::inRange(hsv, cv::Scalar(o.red_hue_above, o.red_min_saturation, o.red_min_value), cv::Scalar(180, 255, 255), high);
  cv::bitwise_or(low, high, mask);
  return largest_blob(mask, o.min_area);
}

Detection find_laser(const Image& frame, const TrackerOptions& o) {
  cv::Mat hsv, mask;
  cv::cvtColor(wrap(frame), hsv, cv::COLOR_BGR2HSV);
  cv::inRange(hsv, cv::Scalar(o.violet_hue_low, o.laser_min_saturation, o.laser_min_value),
              cv::Scalar(o.violet_hue_high, 255, 255), mask);
  Detection d = largest_blob(mask, 1.0);
  if (!d.found) return d;
  // The brightest blob's intensity-weighted centroid (V channel inside the mask).
  std::vector<cv::Mat> channels;
  cv::split(hsv, channels);
  cv::Mat v;
  channels[2].convertTo(v, CV_64F);
  v.setTo(0.0, mask == 0);
  const cv::Moments m = cv::moments(v, false);
  if (m.m00 > 0.0) d.pixel = {m.m10 / m.m00, m.m01 / m.m00};
  return d;
}

bool Calibration::Fit(std::span<const solvers::Vec2> pixels, std::span<const solvers::Vec2> world,
                      Calibration* out, std::string* error) {
  if (pixels.size() != world.size() || pixels.size() < 3) {
    *error = "an affine calibration needs at least 3 reference points with pixel and world coordinates";
    return false;
  }
  const Eigen::Index n = Eigen::Index(pixels.size());
  Eigen::MatrixXd a(n, 3);
  Eigen::MatrixXd b(n, 2);
  for (Eigen::Index i = 0; i < n; ++i) {
    a.row(i) << pixels[std::size_t(i)].x(), pixels[std::size_t(i)].y(), 1.0;
    b.row(i) = world[std::size_t(i)].transpose();
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  if (qr.rank() < 3) {
    *error = "the reference points are collinear: the affine map is not determined";
    return false;
  }
  const Eigen::MatrixXd x = qr.solve(b);  // 3 x 2
  Calibration c;
  c.a_ = x.topRows<2>().transpose();
  c.b_ = x.row(2).transpose();
  c.rms_ = std::sqrt((a * x - b).rowwise().squaredNorm().mean());
  *out = c;
  return true;
}

namespace {

class CaptureSource final : public FrameSource {
 public:
  explicit CaptureSource(cv::VideoCapture cap) : cap_(std::move(cap)), t0_(std::chrono::steady_clock::now()) {}
  bool read(Image* frame, double* time) override {
    cv::Mat m;
    if (!cap_.read(m) || m.empty()) return false;
    *frame = unwrap(m);
    const double pos = cap_.get(cv::CAP_PROP_POS_MSEC);
    *time = pos > 0.0 ? 1e-3 * pos
                      : std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
    return true;
  }

 private:
  cv::VideoCapture cap_;
  std::chrono::steady_clock::time_point t0_;
};

class FolderSource final : public FrameSource {
 public:
  FolderSource(std::vector<std::string> files, double fps) : files_(std::move(files)), fps_(fps) {}
  bool read(Image* frame, double* time) override {
    while (next_ < files_.size()) {
      const cv::Mat m = cv::imread(files_[next_], cv::IMREAD_COLOR);
      const std::size_t index = next_++;
      if (m.empty()) continue;
      *frame = unwrap(m);
      *time = double(index) / fps_;
      return true;
    }
    return false;
  }

 private:
  std::vector<std::string> files_;
  double fps_;
  std::size_t next_ = 0;
};

}  // namespace

std::unique_ptr<FrameSource> open_frames(const std::string& source, double folder_fps, std::string* error) {
  namespace fs = std::filesystem;
  if (fs::is_directory(source)) {
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(source)) {
      const std::string ext = e.path().extension().string();
      if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" || ext == ".tiff")
        files.push_back(e.path().string());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
      *error = source + ": no images (.png, .jpg, .bmp, .tif) in the folder";
      return nullptr;
    }
    return std::make_unique<FolderSource>(std::move(files), folder_fps > 0 ? folder_fps : 30.0);
  }
  const bool index = !source.empty() && std::all_of(source.begin(), source.end(), ::isdigit);
  if (!index && !fs::exists(source)) {
    // Said here rather than after OpenCV has tried every capture backend on it.
    *error = source + ": no such camera device, video file or image folder";
    return nullptr;
  }
  cv::VideoCapture cap;
  if (index) cap.open(std::stoi(source));
  else cap.open(source);
  if (!cap.isOpened()) {
    *error = source + ": cannot open as a camera, a video file or an image folder";
    return nullptr;
  }
  return std::make_unique<CaptureSource>(std::move(cap));
}

bool write_image(const std::string& path, const Image& image, std::string* error) {
  if (!cv::imwrite(path, wrap(image))) {
    *error = path + ": cannot write the image";
    return false;
  }
  return true;
}

Image render_scene(const solvers::Vec2& droplet, const solvers::Vec2& laser, const SceneOptions& o) {
  constexpr int kSuper = 4;  // supersampling of the disk edge
  cv::Mat img(o.height, o.width, CV_32FC3, cv::Scalar(215, 222, 226));  // a pale dish (BGR)
  // The spot first: the droplet floats over it and hides it.
  if (o.draw_laser) {
    const cv::Vec3f violet(255, 60, 200);
    const int r = int(4 * o.laser_sigma) + 1;
    for (int y = std::max(0, int(laser.y()) - r); y <= std::min(o.height - 1, int(laser.y()) + r); ++y)
      for (int x = std::max(0, int(laser.x()) - r); x <= std::min(o.width - 1, int(laser.x()) + r); ++x) {
        const double d2 = (x - laser.x()) * (x - laser.x()) + (y - laser.y()) * (y - laser.y());
        const float g = float(std::exp(-0.5 * d2 / (o.laser_sigma * o.laser_sigma)));
        img.at<cv::Vec3f>(y, x) = (1.0f - g) * img.at<cv::Vec3f>(y, x) + g * violet;
      }
  }
  // The red disk, anti-aliased by 4 x 4 supersampling of its edge.
  const int x0 = std::max(0, int(droplet.x() - o.radius - 2)), x1 = std::min(o.width - 1, int(droplet.x() + o.radius + 2));
  const int y0 = std::max(0, int(droplet.y() - o.radius - 2)), y1 = std::min(o.height - 1, int(droplet.y() + o.radius + 2));
  const cv::Vec3f red(30, 25, 200);
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      int inside = 0;
      for (int sy = 0; sy < kSuper; ++sy)
        for (int sx = 0; sx < kSuper; ++sx) {
          // pixel (x, y) covers [x - 0.5, x + 0.5]: its centre is at x
          const double px = x - 0.5 + (sx + 0.5) / kSuper, py = y - 0.5 + (sy + 0.5) / kSuper;
          inside += (px - droplet.x()) * (px - droplet.x()) + (py - droplet.y()) * (py - droplet.y()) <= o.radius * o.radius;
        }
      const float f = float(inside) / float(kSuper * kSuper);
      img.at<cv::Vec3f>(y, x) = (1.0f - f) * img.at<cv::Vec3f>(y, x) + f * red;
    }
  if (o.blur > 0.0) cv::GaussianBlur(img, img, cv::Size(0, 0), o.blur);
  if (o.noise > 0.0) {
    cv::Mat noise(img.size(), CV_32FC3);
    cv::theRNG().state = o.seed;
    cv::randn(noise, cv::Scalar::all(0.0), cv::Scalar::all(o.noise));
    img += noise;
  }
  cv::Mat out;
  img.convertTo(out, CV_8UC3);  // saturating
  return unwrap(out);
}

}  // namespace marangoni::hw

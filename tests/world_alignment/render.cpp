#include "render.h"

#include <opencv2/imgproc.hpp>

namespace closecap::world::test {

Rigid3 LookAt(const Vec3& eye, const Vec3& target, const Vec3& up) {
  const Vec3 z = (target - eye).normalized();
  const Vec3 x = z.cross(up).normalized();
  const Vec3 y = z.cross(x);
  Mat3 r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  return Rigid3(Quat(r), eye);
}

cv::Mat Background(const CameraIntrinsics& k, std::mt19937& rng) {
  cv::Mat small(k.height / 8 + 1, k.width / 8 + 1, CV_32F);
  std::uniform_real_distribution<float> u(70.f, 180.f);
  for (int r = 0; r < small.rows; ++r)
    for (int c = 0; c < small.cols; ++c) small.at<float>(r, c) = u(rng);
  cv::Mat bg;
  cv::resize(small, bg, cv::Size(k.width, k.height), 0, 0, cv::INTER_CUBIC);
  return bg;
}

void RenderPlanarTexture(const cv::Mat& texture, const Vec3& origin, const Vec3& ex, const Vec3& ey,
                         const CameraIntrinsics& k, const Rigid3& world_from_camera, cv::Mat* image, int ss) {
  // Texel coordinate s (texel centres at integers) -> plane origin + (s + 0.5) step.
  const Rigid3 camera_from_world = world_from_camera.Inverse();
  const Mat3 r = camera_from_world.rotation.toRotationMatrix();
  Mat3 m;
  m.col(0) = r * ex;
  m.col(1) = r * ey;
  m.col(2) = r * (origin + 0.5 * ex + 0.5 * ey) + camera_from_world.translation;
  Mat3 a;  // image pixel -> supersampled pixel (pixel centres stay centred)
  a << ss, 0, 0.5 * (ss - 1), 0, ss, 0.5 * (ss - 1), 0, 0, 1;
  // Only the image rectangle the texture covers is rendered (speed).
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const auto& c : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(texture.cols - 0.5, -0.5),
                        Eigen::Vector2d(texture.cols - 0.5, texture.rows - 0.5),
                        Eigen::Vector2d(-0.5, texture.rows - 0.5)}) {
    const Vec3 p = k.K() * m * Vec3(c.x(), c.y(), 1.0);
    if (p.z() <= 0) {  // crosses the camera plane: render everything
      x0 = y0 = -1e18;
      x1 = y1 = 1e18;
      break;
    }
    x0 = std::min(x0, p.x() / p.z());
    x1 = std::max(x1, p.x() / p.z());
    y0 = std::min(y0, p.y() / p.z());
    y1 = std::max(y1, p.y() / p.z());
  }
  const int c0 = std::max(0, static_cast<int>(std::floor(x0)) - 2), r0 = std::max(0, static_cast<int>(std::floor(y0)) - 2);
  const int c1 = std::min(k.width, static_cast<int>(std::ceil(x1)) + 3), r1 = std::min(k.height, static_cast<int>(std::ceil(y1)) + 3);
  if (c1 <= c0 || r1 <= r0) return;
  const cv::Rect roi(c0, r0, c1 - c0, r1 - r0);
  Mat3 shift = Mat3::Identity();  // full-image pixel -> ROI pixel
  shift(0, 2) = -c0;
  shift(1, 2) = -r0;
  const Mat3 h = a * shift * k.K() * m;
  cv::Mat hm(3, 3, CV_64F);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) hm.at<double>(i, j) = h(i, j);
  const cv::Size big(roi.width * ss, roi.height * ss);
  cv::Mat tex_big, mask_big, ones(texture.size(), CV_32F, cv::Scalar(1.0f));
  cv::warpPerspective(texture, tex_big, hm, big, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  cv::warpPerspective(ones, mask_big, hm, big, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  cv::Mat tex, alpha;
  cv::resize(tex_big, tex, roi.size(), 0, 0, cv::INTER_AREA);
  cv::resize(mask_big, alpha, roi.size(), 0, 0, cv::INTER_AREA);
  // tex is premultiplied by coverage (texture is 0 outside).
  cv::Mat one_minus;
  cv::subtract(cv::Scalar(1.0f), alpha, one_minus);
  cv::Mat dst = (*image)(roi);
  cv::Mat out = dst.mul(one_minus) + tex;
  out.copyTo(dst);
}

void RenderMarker(const cv::aruco::Dictionary& dict, int id, const std::array<Vec3, 4>& corners_world,
                  const CameraIntrinsics& k, const Rigid3& world_from_camera, cv::Mat* image) {
  const int module = 10;
  const int bits = dict.markerSize + 2;
  cv::Mat marker;
  dict.drawMarker(id, bits * module, marker, 1);
  cv::Mat canvas(bits * module + 2 * module, bits * module + 2 * module, CV_8U, cv::Scalar(255));
  marker.copyTo(canvas(cv::Rect(module, module, bits * module, bits * module)));
  cv::Mat tex;
  canvas.convertTo(tex, CV_32F, (230.0 - 25.0) / 255.0, 25.0);  // print contrast, not pure 0/255
  const Vec3 ex = (corners_world[1] - corners_world[0]) / (bits * module);
  const Vec3 ey = (corners_world[3] - corners_world[0]) / (bits * module);
  const Vec3 origin = corners_world[0] - module * ex - module * ey;
  RenderPlanarTexture(tex, origin, ex, ey, k, world_from_camera, image);
}

GrayImage Finish(const cv::Mat& image, double blur_sigma, double noise_sigma, std::mt19937& rng) {
  cv::Mat img = image.clone();
  if (blur_sigma > 0) cv::GaussianBlur(img, img, cv::Size(0, 0), blur_sigma);
  std::normal_distribution<float> n(0.f, static_cast<float>(noise_sigma));
  GrayImage out;
  out.width = img.cols;
  out.height = img.rows;
  out.pixels.resize(static_cast<size_t>(img.cols) * img.rows);
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) {
      const float v = img.at<float>(r, c) + (noise_sigma > 0 ? n(rng) : 0.f);
      out.pixels[static_cast<size_t>(r) * img.cols + c] = cv::saturate_cast<uint8_t>(v);
    }
  return out;
}

// Texture of a ChArUco board drawn from the board's own object points (so the
// test does not depend on the library's drawing axes), `ppm` texels per metre.
cv::Mat CharucoTexture(const cv::aruco::CharucoBoard& board, double ppm) {
  const cv::Size2f size = board.getChessboardSize();
  const float sq = board.getSquareLength();
  const int w = static_cast<int>(std::lround(size.width * sq * ppm));
  const int h = static_cast<int>(std::lround(size.height * sq * ppm));
  cv::Mat tex(h, w, CV_8U, cv::Scalar(255));
  // A square is white iff a marker centre lies in it.
  std::vector<std::vector<bool>> has_marker(size.height, std::vector<bool>(size.width, false));
  for (const auto& c : board.objPoints) {
    const cv::Point3f m = 0.25f * (c[0] + c[1] + c[2] + c[3]);
    has_marker[static_cast<int>(m.y / sq)][static_cast<int>(m.x / sq)] = true;
  }
  const int sq_px = static_cast<int>(std::lround(sq * ppm));
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x)
      if (!has_marker[y][x]) tex(cv::Rect(x * sq_px, y * sq_px, sq_px, sq_px)).setTo(0);
  const int bits = board.dictionary->markerSize + 2;
  for (size_t i = 0; i < board.ids.size(); ++i) {
    cv::Mat marker;
    board.dictionary->drawMarker(board.ids[i], bits * 20, marker, 1);
    const float s = static_cast<float>(bits * 20);
    std::vector<cv::Point2f> src = {{-0.5f, -0.5f}, {s - 0.5f, -0.5f}, {s - 0.5f, s - 0.5f}, {-0.5f, s - 0.5f}};
    std::vector<cv::Point2f> dst;
    for (const auto& c : board.objPoints[i]) dst.emplace_back(c.x * ppm - 0.5f, c.y * ppm - 0.5f);
    cv::warpPerspective(marker, tex, cv::getPerspectiveTransform(src, dst), tex.size(), cv::INTER_NEAREST,
                        cv::BORDER_TRANSPARENT);
  }
  return tex;
}

std::vector<GrayImage> CharucoFrames(const CharucoBoardSpec& spec, const CameraIntrinsics& truth, uint32_t seed,
                                     int count) {
  auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250);
  auto board = cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y, static_cast<float>(spec.square_length_m),
                                               static_cast<float>(spec.marker_length_m), dict);
  const double ppm = 5000;
  cv::Mat tex8 = CharucoTexture(*board, ppm), tex;
  tex8.convertTo(tex, CV_32F, (230.0 - 25.0) / 255.0, 25.0);
  // Board plane: texel (u, v) at board point ((u+0.5)/ppm, (v+0.5)/ppm, 0). The
  // printed side faces the normal of marker 0's corner order.
  const auto& c = board->objPoints[0];
  const Vec3 e1(c[1].x - c[0].x, c[1].y - c[0].y, 0), e3(c[3].x - c[0].x, c[3].y - c[0].y, 0);
  const Vec3 face = e3.cross(e1).normalized();
  const Vec3 centre(0.5 * spec.squares_x * spec.square_length_m, 0.5 * spec.squares_y * spec.square_length_m, 0);
  std::mt19937 rng(seed);
  std::vector<GrayImage> frames;
  for (int i = 0; i < count; ++i) {
    const double tilt = (25 + 4 * (i % 4)) * M_PI / 180, turn = i * 2 * M_PI / 12;
    const Vec3 dir = (std::cos(tilt) * face + std::sin(tilt) * Vec3(std::cos(turn), std::sin(turn), 0)).normalized();
    const Vec3 eye = centre + (0.45 + 0.03 * (i % 3)) * dir;
    const Vec3 offset(0.02 * std::sin(1.7 * i), 0.02 * std::cos(1.3 * i), 0);
    const Rigid3 world_from_camera = LookAt(eye, centre + offset, Vec3(0, -1, 0));
    cv::Mat img = Background(truth, rng);
    RenderPlanarTexture(tex, Vec3::Zero(), Vec3(1.0 / ppm, 0, 0), Vec3(0, 1.0 / ppm, 0), truth, world_from_camera,
                        &img);
    frames.push_back(Finish(img, 0.6, 2.0, rng));
  }
  return frames;
}

}  // namespace closecap::world::test

// --kinect openni2: a Kinect v1 (or any PrimeSense-type sensor) through OpenNI2.
// Compiled only when OpenNI.h and libOpenNI2 were found at configure time.
// Depth is registered to colour by the device (IMAGE_REGISTRATION_DEPTH_TO_COLOR)
// and delivered in millimetres; colour is RGB888. A frame pair is emitted when
// both streams have a new frame; device_timestamp is the depth frame's, in us.
#include <OpenNI.h>

#include <cmath>
#include <mutex>

#include "pipeline/log.h"
#include "recorder/record/kinect.h"
#include "recorder/record/liberty_link.h"

namespace closecap::recorder {

namespace {

std::string OniError(const std::string& what) {
  return what + ": " + openni::OpenNI::getExtendedError();
}

class OpenNI2Source : public KinectSource {
 public:
  ~OpenNI2Source() override {
    depth_.stop();
    color_.stop();
    depth_.destroy();
    color_.destroy();
    device_.close();
    openni::OpenNI::shutdown();
  }

  Status Init() {
    if (openni::OpenNI::initialize() != openni::STATUS_OK) return FailedPrecondition(OniError("OpenNI2 initialise"));
    if (device_.open(openni::ANY_DEVICE) != openni::STATUS_OK)
      return FailedPrecondition(OniError("no OpenNI2 device (is the Kinect plugged in and powered?)"));
    if (depth_.create(device_, openni::SENSOR_DEPTH) != openni::STATUS_OK)
      return FailedPrecondition(OniError("OpenNI2 depth stream"));
    if (color_.create(device_, openni::SENSOR_COLOR) != openni::STATUS_OK)
      return FailedPrecondition(OniError("OpenNI2 colour stream"));
    openni::VideoMode dm = depth_.getVideoMode();
    dm.setResolution(640, 480);
    dm.setFps(30);
    dm.setPixelFormat(openni::PIXEL_FORMAT_DEPTH_1_MM);
    if (depth_.setVideoMode(dm) != openni::STATUS_OK) return FailedPrecondition(OniError("OpenNI2 depth 640x480 mm"));
    openni::VideoMode cm = color_.getVideoMode();
    cm.setResolution(640, 480);
    cm.setFps(30);
    cm.setPixelFormat(openni::PIXEL_FORMAT_RGB888);
    if (color_.setVideoMode(cm) != openni::STATUS_OK) return FailedPrecondition(OniError("OpenNI2 colour 640x480 RGB"));
    if (device_.isImageRegistrationModeSupported(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR))
      device_.setImageRegistrationMode(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR);
    else
      spdlog::warn("OpenNI2 device cannot register depth to colour; depth stays in the depth camera frame");
    device_.setDepthColorSyncEnabled(true);
    if (depth_.start() != openni::STATUS_OK || color_.start() != openni::STATUS_OK)
      return FailedPrecondition(OniError("OpenNI2 start streams"));
    describe_.source = "openni2";
    describe_.serial = device_.getDeviceInfo().getUri();
    describe_.fps = 30;
    const double hfov = color_.getHorizontalFieldOfView();
    const double vfov = color_.getVerticalFieldOfView();
    if (hfov > 0 && vfov > 0) {
      session::KinectIntrinsics k;
      k.fx = 320.0 / std::tan(hfov / 2);
      k.fy = 240.0 / std::tan(vfov / 2);
      intrinsics_ = k;
    }
    return Status::Ok();
  }

  Result<bool> Next(KinectFrame* frame, const std::atomic<bool>& stop) override {
    openni::VideoStream* streams[] = {&depth_, &color_};
    bool have_depth = false, have_color = false;
    int64_t silent_ms = 0;
    while (!stop && !(have_depth && have_color)) {
      int ready = -1;
      openni::Status st = openni::OpenNI::waitForAnyStream(streams, 2, &ready, 100);
      if (st == openni::STATUS_TIME_OUT) {
        silent_ms += 100;
        if (silent_ms > 3000) return IoError("the Kinect sent no frame for 3 s (unplugged?)");
        continue;
      }
      if (st != openni::STATUS_OK) return IoError(OniError("OpenNI2 wait"));
      silent_ms = 0;
      openni::VideoFrameRef f;
      if (streams[ready]->readFrame(&f) != openni::STATUS_OK) return IoError(OniError("OpenNI2 read frame"));
      if (ready == 0) {
        cv::Mat m(f.getHeight(), f.getWidth(), CV_16UC1, const_cast<void*>(f.getData()), f.getStrideInBytes());
        frame->depth_mm = m.clone();
        frame->device_timestamp = static_cast<int64_t>(f.getTimestamp());
        have_depth = true;
      } else {
        cv::Mat m(f.getHeight(), f.getWidth(), CV_8UC3, const_cast<void*>(f.getData()), f.getStrideInBytes());
        cv::Mat bgr(m.rows, m.cols, CV_8UC3);
        for (int y = 0; y < m.rows; ++y) {
          const uchar* s = m.ptr<uchar>(y);
          uchar* d = bgr.ptr<uchar>(y);
          for (int x = 0; x < m.cols; ++x) {
            d[3 * x] = s[3 * x + 2];
            d[3 * x + 1] = s[3 * x + 1];
            d[3 * x + 2] = s[3 * x];
          }
        }
        frame->color_bgr = bgr;
        have_color = true;
      }
    }
    return !stop.load();
  }

  session::KinectDevice Describe() const override { return describe_; }
  std::optional<session::KinectIntrinsics> Intrinsics() const override { return intrinsics_; }

 private:
  openni::Device device_;
  openni::VideoStream depth_, color_;
  session::KinectDevice describe_;
  std::optional<session::KinectIntrinsics> intrinsics_;
};

}  // namespace

Result<std::unique_ptr<KinectSource>> OpenOpenNI2Source() {
  auto src = std::make_unique<OpenNI2Source>();
  CLOSECAP_RETURN_IF_ERROR(src->Init());
  return std::unique_ptr<KinectSource>(std::move(src));
}

}  // namespace closecap::recorder

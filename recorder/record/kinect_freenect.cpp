// --kinect freenect: a Kinect v1 through libfreenect (OpenKinect).
// Compiled only when libfreenect.h and libfreenect were found at configure time
// (Debian: libfreenect-dev). Colour: FREENECT_VIDEO_RGB 640x480; depth:
// FREENECT_DEPTH_REGISTERED (millimetres, registered to colour). A pair is
// emitted when both streams delivered a new image; device_timestamp is the
// depth frame's 32-bit timestamp as libfreenect reports it (device clock ticks).
#include <libfreenect.h>
#include <sys/time.h>

#include <condition_variable>
#include <cstring>
#include <mutex>
#include <thread>

#include "pipeline/log.h"
#include "recorder/record/kinect.h"
#include "recorder/record/liberty_link.h"

namespace closecap::recorder {

namespace {

class FreenectSource : public KinectSource {
 public:
  ~FreenectSource() override {
    running_ = false;
    if (events_.joinable()) events_.join();
    if (dev_) {
      freenect_stop_depth(dev_);
      freenect_stop_video(dev_);
      freenect_close_device(dev_);
    }
    if (ctx_) freenect_shutdown(ctx_);
  }

  Status Init() {
    if (freenect_init(&ctx_, nullptr) < 0) return FailedPrecondition("libfreenect: cannot initialise USB");
    freenect_select_subdevices(ctx_, FREENECT_DEVICE_CAMERA);
    if (freenect_num_devices(ctx_) < 1) return FailedPrecondition("libfreenect: no Kinect found (plugged in and powered?)");
    if (freenect_open_device(ctx_, &dev_, 0) < 0) return FailedPrecondition("libfreenect: cannot open Kinect 0");
    freenect_set_user(dev_, this);
    if (freenect_set_video_mode(dev_, freenect_find_video_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_VIDEO_RGB)) < 0)
      return FailedPrecondition("libfreenect: cannot set 640x480 RGB");
    if (freenect_set_depth_mode(dev_, freenect_find_depth_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_DEPTH_REGISTERED)) < 0)
      return FailedPrecondition("libfreenect: cannot set registered depth (mm)");
    freenect_set_depth_callback(dev_, &FreenectSource::OnDepth);
    freenect_set_video_callback(dev_, &FreenectSource::OnVideo);
    if (freenect_start_depth(dev_) < 0 || freenect_start_video(dev_) < 0)
      return FailedPrecondition("libfreenect: cannot start the streams");
    running_ = true;
    events_ = std::thread([this] {
      while (running_) {
        timeval tv{0, 100000};
        if (freenect_process_events_timeout(ctx_, &tv) < 0) {
          std::lock_guard<std::mutex> lock(mu_);
          error_ = true;
          cv_.notify_all();
          return;
        }
      }
    });
    describe_.source = "freenect";
    describe_.fps = 30;
    return Status::Ok();
  }

  Result<bool> Next(KinectFrame* frame, const std::atomic<bool>& stop) override {
    std::unique_lock<std::mutex> lock(mu_);
    int waited_ms = 0;
    while (!stop && !(new_depth_ && new_color_)) {
      if (error_) return IoError("libfreenect: USB error (Kinect unplugged?)");
      cv_.wait_for(lock, std::chrono::milliseconds(100));
      waited_ms += 100;
      if (!(new_depth_ && new_color_) && waited_ms > 3000) return IoError("the Kinect sent no frame for 3 s");
    }
    if (stop) return false;
    frame->depth_mm = depth_.clone();
    frame->color_bgr = color_bgr_.clone();
    frame->device_timestamp = depth_ts_;
    new_depth_ = new_color_ = false;
    return true;
  }

  session::KinectDevice Describe() const override { return describe_; }
  std::optional<session::KinectIntrinsics> Intrinsics() const override { return std::nullopt; }

 private:
  static void OnDepth(freenect_device* dev, void* data, uint32_t ts) {
    auto* self = static_cast<FreenectSource*>(freenect_get_user(dev));
    std::lock_guard<std::mutex> lock(self->mu_);
    self->depth_ = cv::Mat(480, 640, CV_16UC1, data).clone();
    self->depth_ts_ = ts;
    self->new_depth_ = true;
    self->cv_.notify_all();
  }
  static void OnVideo(freenect_device* dev, void* data, uint32_t /*ts*/) {
    auto* self = static_cast<FreenectSource*>(freenect_get_user(dev));
    cv::Mat rgb(480, 640, CV_8UC3, data);
    cv::Mat bgr(480, 640, CV_8UC3);
    for (int y = 0; y < 480; ++y) {
      const uchar* s = rgb.ptr<uchar>(y);
      uchar* d = bgr.ptr<uchar>(y);
      for (int x = 0; x < 640; ++x) {
        d[3 * x] = s[3 * x + 2];
        d[3 * x + 1] = s[3 * x + 1];
        d[3 * x + 2] = s[3 * x];
      }
    }
    std::lock_guard<std::mutex> lock(self->mu_);
    self->color_bgr_ = bgr;
    self->new_color_ = true;
    self->cv_.notify_all();
  }

  freenect_context* ctx_ = nullptr;
  freenect_device* dev_ = nullptr;
  std::thread events_;
  std::atomic<bool> running_{false};
  std::mutex mu_;
  std::condition_variable cv_;
  cv::Mat depth_, color_bgr_;
  int64_t depth_ts_ = 0;
  bool new_depth_ = false, new_color_ = false, error_ = false;
  session::KinectDevice describe_;
};

}  // namespace

Result<std::unique_ptr<KinectSource>> OpenFreenectSource() {
  auto src = std::make_unique<FreenectSource>();
  CLOSECAP_RETURN_IF_ERROR(src->Init());
  return std::unique_ptr<KinectSource>(std::move(src));
}

}  // namespace closecap::recorder

// Kinect capture for closecap-record: frame sources and the PNG writer pool.
//
// A source delivers frames at the device's pace; the capture thread stamps
// them with the host clock and offers them to a bounded queue. Writer threads
// encode PNGs (fast compression) and write them to temporary names, renamed
// when complete. A full queue means the disk cannot keep up: the frame is
// dropped and counted, never waited for (the tracker stream must not suffer).
#pragma once

#include <opencv2/core.hpp>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "pipeline/session/session.h"
#include "pipeline/status.h"

namespace closecap::recorder {

struct KinectFrame {
  int64_t device_timestamp = 0;
  int64_t host_ns = 0;       // CLOCK_MONOTONIC at arrival
  cv::Mat color_bgr;         // CV_8UC3 (OpenCV BGR order; written as RGB PNG)
  cv::Mat depth_mm;          // CV_16UC1, millimetres, 0 = no reading
};

class KinectSource {
 public:
  virtual ~KinectSource() = default;
  // Blocks until the next frame (or `stop`); returns false at the end of the
  // stream or when stopped. An error means the device failed.
  virtual Result<bool> Next(KinectFrame* frame, const std::atomic<bool>& stop) = 0;
  virtual session::KinectDevice Describe() const = 0;
  virtual std::optional<session::KinectIntrinsics> Intrinsics() const = 0;
};

// "replay:DIR" | "freenect" | "openni2" (the last two only when built with them).
Result<std::unique_ptr<KinectSource>> OpenKinectSource(const std::string& spec);
// Which device sources this build has, e.g. "replay:DIR, freenect".
std::string AvailableKinectSources();

struct KinectWriterOptions {
  int queue_frames = 32;     // frames buffered between capture and writers (~1.5 MB each)
  int writers = 2;           // PNG encoder/writer threads
  int png_compression = 1;   // zlib level: 1 = fast
  Status Check() const;
};

// Captures from `source` into `dir` (color/, depth/, frames.csv) until
// Stop() or until `seconds` (<= 0: no limit) have passed since Start().
class KinectRecorder {
 public:
  KinectRecorder(std::unique_ptr<KinectSource> source, std::filesystem::path dir, KinectWriterOptions options);
  ~KinectRecorder();
  Status Start(double seconds);
  // No frame arriving at or after `stop_host_ns` is kept; returns at once.
  void RequestStop(int64_t stop_host_ns);
  // Stops capturing, writes what is queued, writes frames.csv. Idempotent.
  Status Stop();
  // Rewrites frames.csv atomically with the frames completed so far.
  Status FlushIndex();

  bool failed() const { return failed_.load(); }
  bool disk_full() const { return disk_full_.load(); }
  std::string failure_message() const;
  bool capture_finished() const { return capture_done_.load(); }
  int64_t offered() const { return offered_.load(); }
  int64_t written() const { return written_.load(); }
  int64_t dropped() const { return dropped_.load(); }
  // Mean time a writer spent on one frame (encode + write both PNGs), ms.
  double mean_write_ms() const { return written_ > 0 ? write_ns_.load() * 1e-6 / written_.load() : 0.0; }

 private:
  struct Job {
    int64_t index;
    KinectFrame frame;
  };
  void CaptureLoop();
  void WriterLoop();
  Status WriteFrame(const Job& job, session::FrameRow* row);
  void Fail(const std::string& message, bool disk_full);

  std::unique_ptr<KinectSource> source_;
  std::filesystem::path dir_;
  KinectWriterOptions options_;
  double seconds_ = 0;
  std::atomic<int64_t> end_ns_{INT64_MAX};  // frames stamped at or after this are not kept
  std::thread capture_;
  std::vector<std::thread> writers_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> queue_;
  bool closing_ = false;
  std::atomic<bool> stop_{false}, capture_done_{false}, failed_{false}, disk_full_{false}, stopped_{false};
  std::string failure_message_;
  std::vector<session::FrameRow> rows_;  // guarded by mu_
  std::mutex index_mu_;                  // one frames.csv writer at a time
  std::atomic<int64_t> offered_{0}, written_{0}, dropped_{0}, write_ns_{0};
};

}  // namespace closecap::recorder

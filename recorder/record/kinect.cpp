#include "recorder/record/kinect.h"

#include <fcntl.h>
#include <time.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "recorder/record/liberty_link.h"

namespace closecap::recorder {

#if defined(CLOSECAP_HAVE_FREENECT)
Result<std::unique_ptr<KinectSource>> OpenFreenectSource();
#endif
#if defined(CLOSECAP_HAVE_OPENNI2)
Result<std::unique_ptr<KinectSource>> OpenOpenNI2Source();
#endif

namespace {

void SleepUntil(int64_t mono_ns) {
  timespec ts;
  ts.tv_sec = mono_ns / 1000000000LL;
  ts.tv_nsec = mono_ns % 1000000000LL;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

// Plays a frame folder (frames.csv + images) at its recorded rate, looping it
// for as long as the recording lasts. Images are decoded once, up front, so
// the replay costs what a device costs: nothing but copying.
class ReplaySource : public KinectSource {
 public:
  static Result<std::unique_ptr<KinectSource>> Open(const fs::path& dir) {
    auto rows = session::ReadFramesCsv(dir / "frames.csv");
    if (!rows.ok()) return rows.status().WithContext("Kinect replay folder " + dir.string());
    if (rows->empty()) return DataLoss("Kinect replay folder " + dir.string() + ": frames.csv lists no frames");
    auto src = std::make_unique<ReplaySource>();
    src->dir_ = dir;
    for (const auto& r : *rows) {
      KinectFrame f;
      f.device_timestamp = r.device_timestamp;
      f.color_bgr = cv::imread((dir / r.color_file).string(), cv::IMREAD_COLOR);
      f.depth_mm = cv::imread((dir / r.depth_file).string(), cv::IMREAD_UNCHANGED);
      if (f.color_bgr.empty()) return DataLoss("cannot read colour image " + (dir / r.color_file).string());
      if (f.depth_mm.empty() || f.depth_mm.type() != CV_16UC1)
        return DataLoss("depth image " + (dir / r.depth_file).string() + " is missing or not 16-bit single-channel");
      src->frames_.push_back(std::move(f));
      src->host_.push_back(r.host_timestamp);
    }
    // Frame period from the recorded host times; 30 fps when they do not say.
    double period_ns = 1e9 / 30.0;
    if (src->host_.size() >= 2 && src->host_.back() > src->host_.front())
      period_ns = double(src->host_.back() - src->host_.front()) / double(src->host_.size() - 1);
    src->period_ns_ = period_ns;
    src->describe_.source = "replay:" + fs::absolute(dir).string();
    src->describe_.color_width = src->frames_[0].color_bgr.cols;
    src->describe_.color_height = src->frames_[0].color_bgr.rows;
    src->describe_.depth_width = src->frames_[0].depth_mm.cols;
    src->describe_.depth_height = src->frames_[0].depth_mm.rows;
    src->describe_.fps = std::round(1e9 / period_ns * 1000.0) / 1000.0;
    if (fs::exists(dir / "intrinsics.yaml")) {
      auto k = session::ReadIntrinsicsYaml(dir / "intrinsics.yaml");
      if (!k.ok()) return k.status();
      src->intrinsics_ = *k;
    }
    return std::unique_ptr<KinectSource>(std::move(src));
  }

  Result<bool> Next(KinectFrame* frame, const std::atomic<bool>& stop) override {
    if (start_ns_ == 0) start_ns_ = MonotonicNs();
    const size_t n = frames_.size();
    const int64_t loop = static_cast<int64_t>(next_ / n);
    const size_t i = next_ % n;
    // Absolute schedule: frame k is due at start + k * period (no drift).
    const int64_t due = start_ns_ + static_cast<int64_t>(double(next_) * period_ns_);
    while (!stop) {
      int64_t now = MonotonicNs();
      if (now >= due) break;
      SleepUntil(std::min<int64_t>(due, now + 50000000LL));  // wake up for `stop` at least every 50 ms
    }
    if (stop) return false;
    *frame = frames_[i];  // shares pixel buffers; writers only read them
    const int64_t span = frames_.back().device_timestamp - frames_.front().device_timestamp;
    const int64_t step = n > 1 ? span / int64_t(n - 1) : 1;
    frame->device_timestamp = frames_[i].device_timestamp + loop * (span + step);
    ++next_;
    return true;
  }

  session::KinectDevice Describe() const override { return describe_; }
  std::optional<session::KinectIntrinsics> Intrinsics() const override { return intrinsics_; }

 private:
  fs::path dir_;
  std::vector<KinectFrame> frames_;
  std::vector<int64_t> host_;
  double period_ns_ = 1e9 / 30.0;
  int64_t start_ns_ = 0;
  uint64_t next_ = 0;
  session::KinectDevice describe_;
  std::optional<session::KinectIntrinsics> intrinsics_;
};

// Writes `data` to `path` through a temporary name; ENOSPC is reported as such.
int WriteWhole(const fs::path& path, const std::vector<uchar>& data) {
  fs::path tmp = TempSiblingPath(path);
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return errno;
  size_t off = 0;
  int err = 0;
  while (off < data.size()) {
    ssize_t n = ::write(fd, data.data() + off, data.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      err = errno;
      break;
    }
    off += static_cast<size_t>(n);
  }
  if (::close(fd) != 0 && err == 0) err = errno;
  if (err == 0 && ::rename(tmp.c_str(), path.c_str()) != 0) err = errno;
  if (err != 0) ::unlink(tmp.c_str());
  return err;
}

}  // namespace

Result<std::unique_ptr<KinectSource>> OpenKinectSource(const std::string& spec) {
  if (spec.rfind("replay:", 0) == 0) return ReplaySource::Open(spec.substr(7));
  if (spec == "freenect") {
#if defined(CLOSECAP_HAVE_FREENECT)
    return OpenFreenectSource();
#else
    return FailedPrecondition("this closecap-record was built without libfreenect (not found at configure time); "
                              "available: " + AvailableKinectSources());
#endif
  }
  if (spec == "openni2") {
#if defined(CLOSECAP_HAVE_OPENNI2)
    return OpenOpenNI2Source();
#else
    return FailedPrecondition("this closecap-record was built without OpenNI2 (not found at configure time); "
                              "available: " + AvailableKinectSources());
#endif
  }
  return InvalidArgument("unknown Kinect source '" + spec + "' (expected freenect, openni2, replay:DIR or none)");
}

std::string AvailableKinectSources() {
  std::string s = "replay:DIR";
#if defined(CLOSECAP_HAVE_FREENECT)
  s += ", freenect";
#endif
#if defined(CLOSECAP_HAVE_OPENNI2)
  s += ", openni2";
#endif
  return s;
}

Status KinectWriterOptions::Check() const {
  if (queue_frames < 1) return InvalidArgument("Kinect queue must hold at least 1 frame");
  if (writers < 1 || writers > 16) return InvalidArgument("Kinect writers must be 1..16");
  if (png_compression < 0 || png_compression > 9) return InvalidArgument("PNG compression must be 0..9");
  return Status::Ok();
}

KinectRecorder::KinectRecorder(std::unique_ptr<KinectSource> source, fs::path dir, KinectWriterOptions options)
    : source_(std::move(source)), dir_(std::move(dir)), options_(options) {}

KinectRecorder::~KinectRecorder() { (void)Stop(); }

Status KinectRecorder::Start(double seconds) {
  CLOSECAP_RETURN_IF_ERROR(options_.Check());
  std::error_code ec;
  fs::create_directories(dir_ / "color", ec);
  if (ec) return IoError("cannot create " + (dir_ / "color").string() + ": " + ec.message());
  fs::create_directories(dir_ / "depth", ec);
  if (ec) return IoError("cannot create " + (dir_ / "depth").string() + ": " + ec.message());
  CLOSECAP_RETURN_IF_ERROR(FlushIndex());  // frames.csv exists from the start (header only)
  seconds_ = seconds;
  for (int i = 0; i < options_.writers; ++i) writers_.emplace_back([this] { WriterLoop(); });
  capture_ = std::thread([this] { CaptureLoop(); });
  return Status::Ok();
}

void KinectRecorder::Fail(const std::string& message, bool disk_full) {
  std::lock_guard<std::mutex> lock(mu_);
  if (!failed_) failure_message_ = message;
  failed_ = true;
  if (disk_full) disk_full_ = true;
}

std::string KinectRecorder::failure_message() const {
  std::lock_guard<std::mutex> lock(const_cast<std::mutex&>(mu_));
  return failure_message_;
}

void KinectRecorder::CaptureLoop() {
  const int64_t start = MonotonicNs();
  if (seconds_ > 0) {
    int64_t window_end = start + static_cast<int64_t>(seconds_ * 1e9);
    int64_t cur = end_ns_.load();
    while (window_end < cur && !end_ns_.compare_exchange_weak(cur, window_end)) {
    }
  }
  int64_t index = 0;
  while (!stop_) {
    KinectFrame f;
    auto r = source_->Next(&f, stop_);
    if (!r.ok()) {
      Fail("Kinect: " + r.status().message(), false);
      break;
    }
    if (!*r) break;
    f.host_ns = MonotonicNs();
    if (f.host_ns >= end_ns_.load()) break;
    offered_++;
    std::unique_lock<std::mutex> lock(mu_);
    if (static_cast<int>(queue_.size()) >= options_.queue_frames || failed_) {
      dropped_++;  // the disk is behind (or failed): drop, never wait
    } else {
      queue_.push_back(Job{index, std::move(f)});
      cv_.notify_one();
    }
    ++index;
  }
  capture_done_ = true;
}

Status KinectRecorder::WriteFrame(const Job& job, session::FrameRow* row) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06lld.png", static_cast<long long>(job.index));
  row->index = job.index;
  row->device_timestamp = job.frame.device_timestamp;
  row->host_timestamp = job.frame.host_ns;
  row->color_file = std::string("color/") + name;
  row->depth_file = std::string("depth/") + name;
  // RLE strategy: ~15% less CPU than the default at level 1 and smaller files
  // (measured on the Redwood frames: 14 vs 17 ms colour, 6.5 vs 7.5 ms depth).
  const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, options_.png_compression, cv::IMWRITE_PNG_STRATEGY,
                                   cv::IMWRITE_PNG_STRATEGY_RLE};
  std::vector<uchar> buf;
  for (int k = 0; k < 2; ++k) {
    const cv::Mat& m = k == 0 ? job.frame.color_bgr : job.frame.depth_mm;
    const std::string& rel = k == 0 ? row->color_file : row->depth_file;
    bool ok = false;
    try {
      ok = cv::imencode(".png", m, buf, params);
    } catch (const cv::Exception& e) {
      return Internal("cannot encode " + rel + ": " + e.what());
    }
    if (!ok) return Internal("cannot encode " + rel);
    int err = WriteWhole(dir_ / rel, buf);
    if (err != 0)
      return Status(err == ENOSPC || err == EDQUOT ? StatusCode::kIoError : StatusCode::kIoError,
                    std::string(err == ENOSPC || err == EDQUOT ? "disk full: " : "") + "cannot write " +
                        (dir_ / rel).string() + ": " + std::strerror(err));
  }
  return Status::Ok();
}

void KinectRecorder::WriterLoop() {
  while (true) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return !queue_.empty() || closing_; });
      if (queue_.empty()) return;
      job = std::move(queue_.front());
      queue_.pop_front();
    }
    if (failed_) {
      dropped_++;
      continue;
    }
    session::FrameRow row;
    const int64_t t0 = MonotonicNs();
    Status st = WriteFrame(job, &row);
    write_ns_ += MonotonicNs() - t0;
    if (!st.ok()) {
      dropped_++;
      Fail(st.message(), st.message().rfind("disk full", 0) == 0);
      continue;
    }
    std::lock_guard<std::mutex> lock(mu_);
    rows_.push_back(std::move(row));
    written_++;
  }
}

Status KinectRecorder::FlushIndex() {
  std::lock_guard<std::mutex> ilock(index_mu_);
  std::vector<session::FrameRow> rows;
  {
    std::lock_guard<std::mutex> lock(mu_);
    rows = rows_;
  }
  std::sort(rows.begin(), rows.end(),
            [](const session::FrameRow& a, const session::FrameRow& b) { return a.index < b.index; });
  return session::WriteFramesCsv(dir_ / "frames.csv", rows);
}

void KinectRecorder::RequestStop(int64_t stop_host_ns) {
  int64_t cur = end_ns_.load();
  while (stop_host_ns < cur && !end_ns_.compare_exchange_weak(cur, stop_host_ns)) {
  }
  stop_ = true;
}

Status KinectRecorder::Stop() {
  if (stopped_.exchange(true)) return Status::Ok();
  stop_ = true;
  if (capture_.joinable()) capture_.join();
  {
    std::lock_guard<std::mutex> lock(mu_);
    closing_ = true;
  }
  cv_.notify_all();
  for (auto& t : writers_)
    if (t.joinable()) t.join();
  Status st = FlushIndex();
  if (!st.ok()) Fail(st.message(), true);
  return st;
}

}  // namespace closecap::recorder

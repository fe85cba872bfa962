// The recorder's side of the LIBERTY serial link: raw termios, the ^V
// handshake, the configuration commands and a reader thread that appends the
// bytes exactly as received to liberty/<label>.txt with one .idx line per read.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "pipeline/session/session.h"
#include "pipeline/status.h"

namespace closecap::recorder {

// Why a capture ended on its own.
enum class Failure : int { kNone = 0, kDeviceLost, kDiskFull, kIoError };

class LibertyLink {
 public:
  // Opens `port` (a tty or pty), raw 115200 8N1, no flow control.
  static Result<std::unique_ptr<LibertyLink>> Open(const std::string& port);
  ~LibertyLink();

  // Stops any continuous output left from an earlier run, then sends ^V and
  // returns the identification text verbatim (error when the device is silent).
  Result<std::string> Identify();

  // Sends each command followed by CR, ~30 ms apart. Bytes the device answers
  // (errors) are returned so the caller can refuse a bad configuration.
  Result<std::string> SendConfiguration(const std::vector<std::string>& commands);

  // Creates `txt_path`/`idx_path` (refusing existing files), sends C and
  // starts the reader thread. The reader only copies bytes (no parsing), so
  // nothing can slow it down but the disk.
  Status StartCapture(const std::string& txt_path, const std::string& idx_path);

  // Sends P (the device answers with one frame and leaves continuous mode),
  // keeps reading until the line is quiet, then closes and fsyncs the files.
  Status StopCapture();

  Failure failure() const { return static_cast<Failure>(failure_.load()); }
  std::string failure_message() const;
  uint64_t bytes() const { return bytes_.load(); }
  uint64_t chunks() const { return chunks_.load(); }

 private:
  explicit LibertyLink(int fd, std::string port);
  Status WriteAll(const std::string& bytes);
  // Reads until `quiet_ms` pass without a byte (after at least one), or
  // `silent_ms` pass with none at all, or `max_ms` in total.
  std::string ReadUntilQuiet(int quiet_ms, int max_ms, int silent_ms);
  void ReaderLoop();
  void WriterLoop();
  void SyncLoop();
  void Fail(Failure f, const std::string& message);

  int fd_ = -1;
  std::string port_;
  int txt_fd_ = -1, idx_fd_ = -1;
  std::string txt_path_, idx_path_;
  struct Chunk {
    session::IdxEntry entry;
    std::string data;
  };
  // Tracker data read but not yet written: bounded only by this much memory
  // (about 15 minutes of 16 stations at 240 Hz), never by dropping bytes.
  static constexpr size_t kMaxQueuedBytes = size_t(256) << 20;
  std::thread reader_, writer_, syncer_;
  std::mutex queue_mu_;
  std::condition_variable queue_cv_;
  std::deque<Chunk> queue_;
  size_t queued_bytes_ = 0;
  bool reader_done_ = false;  // guarded by queue_mu_
  std::atomic<bool> stop_requested_{false}, writer_done_{false};
  std::atomic<int64_t> stop_sent_ns_{0};
  std::atomic<int> failure_{0};
  mutable std::mutex mu_;
  std::string failure_message_;
  std::atomic<uint64_t> bytes_{0}, chunks_{0};
};

int64_t MonotonicNs();
int64_t WallNs();

}  // namespace closecap::recorder

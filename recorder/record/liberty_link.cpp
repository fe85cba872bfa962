#include "recorder/record/liberty_link.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "pipeline/log.h"
#include "pipeline/session/session.h"

namespace closecap::recorder {

int64_t MonotonicNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}
int64_t WallNs() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return int64_t(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

namespace {

// Writes everything or reports errno (ENOSPC for a full disk).
int WriteFd(int fd, const char* p, size_t n, size_t* written) {
  *written = 0;
  while (*written < n) {
    ssize_t r = ::write(fd, p + *written, n - *written);
    if (r < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    *written += static_cast<size_t>(r);
  }
  return 0;
}

}  // namespace

LibertyLink::LibertyLink(int fd, std::string port) : fd_(fd), port_(std::move(port)) {}

LibertyLink::~LibertyLink() {
  stop_requested_ = true;
  stop_sent_ns_ = 1;
  if (reader_.joinable()) reader_.join();
  if (writer_.joinable()) writer_.join();
  if (syncer_.joinable()) syncer_.join();
  if (txt_fd_ >= 0) ::close(txt_fd_);
  if (idx_fd_ >= 0) ::close(idx_fd_);
  if (fd_ >= 0) ::close(fd_);
}

Result<std::unique_ptr<LibertyLink>> LibertyLink::Open(const std::string& port) {
  int fd = ::open(port.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return NotFound("cannot open LIBERTY port " + port + ": " + std::strerror(errno));
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) {
    int err = errno;
    ::close(fd);
    return FailedPrecondition(port + " is not a serial port: " + std::strerror(err));
  }
  cfmakeraw(&tio);
  tio.c_cflag &= ~(CSTOPB | PARENB | CRTSCTS | CSIZE);
  tio.c_cflag |= CS8 | CLOCAL | CREAD;
  tio.c_iflag &= ~(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  cfsetispeed(&tio, B115200);
  cfsetospeed(&tio, B115200);
  if (tcsetattr(fd, TCSANOW, &tio) != 0) {
    int err = errno;
    ::close(fd);
    return IoError("cannot configure " + port + " (115200 8N1 raw): " + std::strerror(err));
  }
  return std::unique_ptr<LibertyLink>(new LibertyLink(fd, port));
}

Status LibertyLink::WriteAll(const std::string& bytes) {
  size_t off = 0;
  int64_t deadline = MonotonicNs() + 2000000000LL;
  while (off < bytes.size()) {
    ssize_t n = ::write(fd_, bytes.data() + off, bytes.size() - off);
    if (n > 0) {
      off += static_cast<size_t>(n);
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EINTR)
      return IoError("cannot write to LIBERTY port " + port_ + ": " + std::strerror(errno));
    if (MonotonicNs() > deadline) return IoError("LIBERTY port " + port_ + " does not accept commands (2 s)");
    pollfd pfd{fd_, POLLOUT, 0};
    poll(&pfd, 1, 20);
  }
  tcdrain(fd_);
  return Status::Ok();
}

std::string LibertyLink::ReadUntilQuiet(int quiet_ms, int max_ms, int silent_ms) {
  std::string out;
  int64_t start = MonotonicNs();
  int64_t last = start;
  char buf[4096];
  while (true) {
    int64_t now = MonotonicNs();
    if ((now - start) / 1000000 >= max_ms) break;
    if (!out.empty() && (now - last) / 1000000 >= quiet_ms) break;
    if (out.empty() && (now - start) / 1000000 >= silent_ms) break;  // nothing to read
    pollfd pfd{fd_, POLLIN, 0};
    int r = poll(&pfd, 1, 20);
    if (r > 0 && (pfd.revents & POLLIN)) {
      ssize_t n = ::read(fd_, buf, sizeof(buf));
      if (n > 0) {
        out.append(buf, static_cast<size_t>(n));
        last = MonotonicNs();
      }
    } else if (r > 0 && (pfd.revents & (POLLHUP | POLLERR))) {
      break;
    }
  }
  return out;
}

Result<std::string> LibertyLink::Identify() {
  // A device left in continuous mode (earlier crash) would bury the answer in
  // data: stop it, let the line go quiet, and drop what is pending.
  CLOSECAP_RETURN_IF_ERROR(WriteAll("P"));
  ReadUntilQuiet(100, 1500, 300);
  tcflush(fd_, TCIFLUSH);
  CLOSECAP_RETURN_IF_ERROR(WriteAll("\x16\r"));
  std::string ident = ReadUntilQuiet(200, 3000, 2000);
  if (ident.empty())
    return FailedPrecondition("no answer to ^V (who-am-I) from the LIBERTY on " + port_ +
                              ": is it powered, connected and set to 115200 baud?");
  return ident;
}

Result<std::string> LibertyLink::SendConfiguration(const std::vector<std::string>& commands) {
  std::string answers;
  for (const auto& c : commands) {
    CLOSECAP_RETURN_IF_ERROR(WriteAll(c + "\r"));
    answers += ReadUntilQuiet(30, 300, 40);
  }
  return answers;
}

Status LibertyLink::StartCapture(const std::string& txt_path, const std::string& idx_path) {
  txt_path_ = txt_path;
  idx_path_ = idx_path;
  txt_fd_ = ::open(txt_path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (txt_fd_ < 0) return IoError("cannot create " + txt_path + ": " + std::strerror(errno));
  idx_fd_ = ::open(idx_path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (idx_fd_ < 0) return IoError("cannot create " + idx_path + ": " + std::strerror(errno));
  size_t w;
  if (int err = WriteFd(idx_fd_, session::kIdxHeader.data(), session::kIdxHeader.size(), &w))
    return IoError("cannot write " + idx_path + ": " + std::strerror(err));
  tcflush(fd_, TCIFLUSH);  // configuration answers are not part of the recording
  reader_ = std::thread([this] { ReaderLoop(); });
  writer_ = std::thread([this] { WriterLoop(); });
  syncer_ = std::thread([this] { SyncLoop(); });
  Status st = WriteAll("C\r");
  if (!st.ok()) Fail(Failure::kDeviceLost, st.message());
  return st;
}

void LibertyLink::Fail(Failure f, const std::string& message) {
  int expected = 0;
  if (failure_.compare_exchange_strong(expected, static_cast<int>(f))) {
    std::lock_guard<std::mutex> lock(mu_);
    failure_message_ = message;
  }
}

std::string LibertyLink::failure_message() const {
  std::lock_guard<std::mutex> lock(mu_);
  return failure_message_;
}

void LibertyLink::ReaderLoop() {
  // Reads only; the writer thread owns the files, so a slow disk never keeps
  // bytes waiting in the small kernel tty buffer (where they could be lost).
  uint64_t offset = 0;
  int64_t last_data_ns = MonotonicNs();
  std::vector<char> buf(1 << 16);
  while (true) {
    if (stop_requested_) {
      int64_t now = MonotonicNs();
      int64_t sent = stop_sent_ns_.load();
      // After P: wait for its frame and for the line to go quiet (max 1 s).
      if (sent != 0 && ((now - sent > 150000000LL && now - last_data_ns > 100000000LL) || now - sent > 1000000000LL))
        break;
      if (failure() != Failure::kNone) break;
    }
    pollfd pfd{fd_, POLLIN, 0};
    int r = poll(&pfd, 1, 50);
    if (r < 0) {
      if (errno == EINTR) continue;
      Fail(Failure::kIoError, std::string("poll on LIBERTY port ") + port_ + ": " + std::strerror(errno));
      break;
    }
    if (r == 0) continue;
    ssize_t n = ::read(fd_, buf.data(), buf.size());
    const int64_t mono = MonotonicNs();
    const int64_t wall = WallNs();
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
    if (n <= 0) {
      // EOF/EIO on a tty: the device (USB adapter or pty) went away.
      Fail(Failure::kDeviceLost, "LIBERTY on " + port_ + " disconnected" +
                                     (n < 0 ? std::string(" (") + std::strerror(errno) + ")" : std::string()) +
                                     " after " + std::to_string(offset) + " bytes");
      break;
    }
    last_data_ns = mono;
    Chunk c{session::IdxEntry{offset, mono, wall}, std::string(buf.data(), static_cast<size_t>(n))};
    offset += static_cast<uint64_t>(n);
    std::lock_guard<std::mutex> lock(queue_mu_);
    queued_bytes_ += c.data.size();
    if (queued_bytes_ > kMaxQueuedBytes) {
      Fail(Failure::kIoError, "the disk is too slow: " + std::to_string(queued_bytes_ >> 20) +
                                  " MB of tracker data waiting to be written to " + txt_path_);
    }
    queue_.push_back(std::move(c));
    queue_cv_.notify_one();
  }
  {
    std::lock_guard<std::mutex> lock(queue_mu_);
    reader_done_ = true;
  }
  queue_cv_.notify_all();
}

void LibertyLink::WriterLoop() {
  bool files_ok = true;
  uint64_t written_total = 0;
  while (true) {
    Chunk c;
    {
      std::unique_lock<std::mutex> lock(queue_mu_);
      queue_cv_.wait(lock, [this] { return !queue_.empty() || reader_done_; });
      if (queue_.empty()) break;
      c = std::move(queue_.front());
      queue_.pop_front();
      queued_bytes_ -= c.data.size();
    }
    if (!files_ok) continue;  // disk failed: the stop is on its way
    size_t written = 0;
    int err = WriteFd(txt_fd_, c.data.data(), c.data.size(), &written);
    if (written > 0) {
      std::string line = session::FormatIdxEntry(c.entry);
      size_t wi;
      int err2 = WriteFd(idx_fd_, line.data(), line.size(), &wi);
      if (err == 0) err = err2;
      written_total += written;
      bytes_ = written_total;
      ++chunks_;
    }
    if (err != 0) {
      files_ok = false;
      Fail(err == ENOSPC || err == EDQUOT ? Failure::kDiskFull : Failure::kIoError,
           "cannot write " + txt_path_ + " at byte " + std::to_string(written_total) + ": " + std::strerror(err));
    }
  }
  writer_done_ = true;
}

void LibertyLink::SyncLoop() {
  // fdatasync twice a second: a kill or power cut loses at most ~0.5 s.
  while (!writer_done_) {
    for (int i = 0; i < 10 && !writer_done_; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    for (int fd : {txt_fd_, idx_fd_}) {
      if (::fdatasync(fd) != 0) {
        int err = errno;
        Fail(err == ENOSPC || err == EDQUOT ? Failure::kDiskFull : Failure::kIoError,
             "cannot flush " + txt_path_ + ": " + std::strerror(err));
      }
    }
  }
}

Status LibertyLink::StopCapture() {
  Status st;
  if (failure() != Failure::kDeviceLost) {
    Status w = WriteAll("P");
    if (!w.ok()) spdlog::warn("{}", w.message());
  }
  stop_sent_ns_ = MonotonicNs();
  stop_requested_ = true;
  if (reader_.joinable()) reader_.join();
  if (writer_.joinable()) writer_.join();
  if (syncer_.joinable()) syncer_.join();
  for (int* fd : {&txt_fd_, &idx_fd_}) {
    if (*fd < 0) continue;
    if (::fsync(*fd) != 0 && st.ok()) st = IoError("cannot flush " + txt_path_ + ": " + std::strerror(errno));
    if (::close(*fd) != 0 && st.ok()) st = IoError("cannot close " + txt_path_ + ": " + std::strerror(errno));
    *fd = -1;
  }
  return st;
}

}  // namespace closecap::recorder

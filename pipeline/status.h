// Status results used across closecap: every fallible operation returns a
// Status (or a Result<T>) that says what went wrong in words, instead of a
// bare bool. Messages name the session, take, file and cause where known.
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace closecap {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,   // bad config value, bad command-line argument
  kNotFound,          // missing file, missing artifact
  kDataLoss,          // corrupt or truncated input
  kFailedPrecondition,
  kIoError,           // read/write failure, disk full
  kInterrupted,       // Ctrl-C / SIGTERM
  kInternal,
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message)
      : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  std::string ToString() const;

  // Prefix the message with context ("session s01, take t02: ...").
  Status WithContext(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status DataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status Interrupted(std::string m) { return {StatusCode::kInterrupted, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

// A value or the Status explaining why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {}  // NOLINT
  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() { return *value_; }
  const T& operator*() const { return *value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace closecap

#define CLOSECAP_RETURN_IF_ERROR(expr)          \
  do {                                          \
    ::closecap::Status _st = (expr);            \
    if (!_st.ok()) return _st;                  \
  } while (0)

#define CLOSECAP_CONCAT_INNER(a, b) a##b
#define CLOSECAP_CONCAT(a, b) CLOSECAP_CONCAT_INNER(a, b)
#define CLOSECAP_ASSIGN_OR_RETURN(lhs, expr)                          \
  auto CLOSECAP_CONCAT(_res_, __LINE__) = (expr);                     \
  if (!CLOSECAP_CONCAT(_res_, __LINE__).ok())                         \
    return CLOSECAP_CONCAT(_res_, __LINE__).status();                 \
  lhs = std::move(CLOSECAP_CONCAT(_res_, __LINE__)).value()

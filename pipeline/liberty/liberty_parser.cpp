#include "pipeline/liberty/liberty_parser.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>

namespace closecap::liberty {

namespace {

constexpr double kPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                             1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

// A record attempt that runs out of bytes beyond this is corrupt (the manual
// bounds a whole frame by 1000 bytes; this also bounds the carry buffer).
constexpr size_t kMaxRecordBytes = 2048;
// Bytes appended to the carry buffer per step while it is not empty.
constexpr size_t kCarryStep = 4096;

enum Outcome { kOk = 0, kNeedMore = 1, kFail = 2 };

inline bool IsDigit(char c) { return static_cast<unsigned char>(c - '0') < 10; }
inline bool IsTerminator(char c) { return c == ' ' || c == '\r' || c == '\n'; }

// Field readers. Each advances `p` on success; on failure `why` says what was
// expected and `p` points at the offending byte. kNeedMore means the bytes ran
// out before a decision, so the same call on a longer buffer decides the same
// way (this is what makes the output independent of chunk boundaries).
struct Cursor {
  const char* p;
  const char* end;
  int newlines = 0;
  const char* why = nullptr;
};

inline int SkipSpaces(Cursor& c) {
  while (c.p < c.end && *c.p == ' ') ++c.p;
  return c.p == c.end ? kNeedMore : kOk;
}

inline int Fail(Cursor& c, const char* why) {
  c.why = why;
  return kFail;
}

// [spaces] [sign [spaces]] digits '.' exactly `decimals` digits, then a blank/CR/LF.
// Returns the digits as an integer-valued double (value * 10^decimals).
// Fast paths for the exact device layouts (8 bytes + blank), taken only when
// the bytes match the layout completely; they give the same value and end
// position as the general reader below, which handles everything else. They
// avoid the data-dependent branches (sign position, digit count) that cost
// most of the time in the general reader.
enum ByteClass : uint8_t { kClsDigit = 0, kClsSpace = 1, kClsMinus = 2, kClsPlus = 3, kClsOther = 4 };
struct Tables {
  uint8_t cls[256];
  bool valid3[125];  // bytes 0..2 of "Sxxx.xxx" form [blank]* [sign]? [digit]*
  Tables() {
    for (int i = 0; i < 256; ++i) {
      cls[i] = (i >= '0' && i <= '9') ? kClsDigit : i == ' ' ? kClsSpace : i == '-' ? kClsMinus
               : i == '+' ? kClsPlus : kClsOther;
    }
    for (int k = 0; k < 125; ++k) {
      int c[3] = {k / 25, (k / 5) % 5, k % 5};
      int state = 0;  // 0 blanks, 1 after sign, 2 digits
      bool ok = true;
      for (int j = 0; j < 3 && ok; ++j) {
        if (c[j] == kClsSpace) ok = state == 0;
        else if (c[j] == kClsMinus || c[j] == kClsPlus) { ok = state == 0; state = 1; }
        else if (c[j] == kClsDigit) state = 2;
        else ok = false;
      }
      valid3[k] = ok;
    }
  }
};
const Tables kTables;

inline uint64_t Load8(const char* f) {
  uint64_t x;
  std::memcpy(&x, f, 8);  // little-endian: f[0] is the low byte
  return x;
}
// True when every byte selected by `mask` (0xFF per byte) is an ASCII digit.
inline bool DigitsAt(uint64_t x, uint64_t mask) {
  const uint64_t hi = x & 0xF0F0F0F0F0F0F0F0ull & mask;
  const uint64_t lo = ((x & 0x0F0F0F0F0F0F0F0Full) + 0x0606060606060606ull) & 0x1010101010101010ull & mask;
  return hi == (0x3030303030303030ull & mask) && lo == 0;
}
// Eight digit values (one per byte, f[0] most significant) to their number.
inline uint64_t Swar8(uint64_t d) {
  d = (d * 10 + (d >> 8)) & 0x00FF00FF00FF00FFull;
  d = (d * 100 + (d >> 16)) & 0x0000FFFF0000FFFFull;
  return (d * 10000 + (d >> 32)) & 0xFFFFFFFFull;
}

// "Sxxx.xxx" + blank/CR/LF; needs 9 readable bytes.
inline bool FastFixed3(const char* f, double* out) {
  const uint64_t x = Load8(f);
  // Bytes 3, 5, 6, 7 digits, byte 4 '.', byte 8 a terminator.
  if (!DigitsAt(x, 0xFFFFFF00FF000000ull) || f[4] != '.' || !IsTerminator(f[8])) return false;
  const uint8_t* cls = kTables.cls;
  unsigned c0 = cls[static_cast<unsigned char>(f[0])], c1 = cls[static_cast<unsigned char>(f[1])],
           c2 = cls[static_cast<unsigned char>(f[2])];
  if (!kTables.valid3[c0 * 25 + c1 * 5 + c2]) return false;
  const uint64_t mask = 0xFFFFFF00FF000000ull | (c0 == kClsDigit ? 0xFFull : 0) |
                        (c1 == kClsDigit ? 0xFF00ull : 0) | (c2 == kClsDigit ? 0xFF0000ull : 0);
  const uint64_t v = Swar8(x & 0x0F0F0F0F0F0F0F0Full & mask);  // int_part * 10^4 + frac ('.' counts 0)
  const uint64_t m = (v / 10000) * 1000 + v % 10000;
  const bool neg = (c0 == kClsMinus) | (c1 == kClsMinus) | (c2 == kClsMinus);
  const double d = static_cast<double>(m);
  *out = neg ? -d : d;
  return true;
}

// "Sx.xxxxx" + blank/CR/LF; needs 9 readable bytes.
inline bool FastFixed5(const char* f, double* out) {
  const uint64_t x = Load8(f);
  unsigned c0 = kTables.cls[static_cast<unsigned char>(f[0])];
  // Bytes 1, 3..7 digits, byte 2 '.', byte 0 a sign or blank, byte 8 a terminator.
  if (!DigitsAt(x, 0xFFFFFFFFFF00FF00ull) || f[2] != '.' || c0 == kClsDigit || c0 == kClsOther ||
      !IsTerminator(f[8]))
    return false;
  const uint64_t v = Swar8(x & 0x0F0F0F0F0F0F0F0Full & 0xFFFFFFFFFF00FF00ull);  // d1 * 10^6 + frac
  const uint64_t d1 = static_cast<uint64_t>(f[1] - '0');
  const double d = static_cast<double>(v - d1 * 900000);
  *out = c0 == kClsMinus ? -d : d;
  return true;
}

inline int ReadFixed(Cursor& c, int decimals, double* out) {
  if (c.end - c.p >= 9 && (decimals == 3 ? FastFixed3(c.p, out) : decimals == 5 && FastFixed5(c.p, out))) {
    c.p += 8;
    if (*c.p == ' ') ++c.p;  // the field's trailing blank
    return kOk;
  }
  if (SkipSpaces(c)) return kNeedMore;
  bool neg = false;
  if (*c.p == '-' || *c.p == '+') {
    neg = *c.p == '-';
    ++c.p;
    if (SkipSpaces(c)) return kNeedMore;
  }
  uint64_t m = 0;
  int nd = 0;
  while (c.p < c.end && IsDigit(*c.p)) {
    m = m * 10 + static_cast<uint64_t>(*c.p - '0');
    ++c.p;
    if (++nd > 7) return Fail(c, "too many integer digits in a fixed-point field");
  }
  if (c.p == c.end) return kNeedMore;
  if (nd == 0) return Fail(c, "expected a digit");
  if (*c.p != '.') return Fail(c, "expected '.' in a fixed-point field");
  ++c.p;
  for (int i = 0; i < decimals; ++i) {
    if (c.p == c.end) return kNeedMore;
    if (!IsDigit(*c.p)) return Fail(c, "expected a decimal digit");
    m = m * 10 + static_cast<uint64_t>(*c.p - '0');
    ++c.p;
  }
  if (c.p == c.end) return kNeedMore;
  if (!IsTerminator(*c.p)) return Fail(c, "expected a blank after a number");
  if (*c.p == ' ') ++c.p;  // the field's trailing blank
  // Unscaled: the caller divides by 10^decimals (a correctly rounded division,
  // so the result equals strtod's), batched per item so the divisions pipeline.
  double v = static_cast<double>(m);
  *out = neg ? -v : v;
  return kOk;
}

template <int N>
inline void Scale(double* v, double pow10) {
  for (int i = 0; i < N; ++i) v[i] /= pow10;
}

// [spaces] [sign] d '.' d{1,9} 'E' sign d{1,3}, then a blank/CR/LF.
inline int ReadExtended(Cursor& c, double* out) {
  if (SkipSpaces(c)) return kNeedMore;
  const char* start = c.p;
  bool neg = false;
  if (*c.p == '-' || *c.p == '+') {
    neg = *c.p == '-';
    ++c.p;
  }
  uint64_t m = 0;
  int nd = 0, nf = 0;
  while (c.p < c.end && IsDigit(*c.p)) {
    m = m * 10 + static_cast<uint64_t>(*c.p - '0');
    ++c.p;
    if (++nd > 2) return Fail(c, "too many integer digits in an extended-precision field");
  }
  if (c.p == c.end) return kNeedMore;
  if (nd == 0) return Fail(c, "expected a digit");
  if (*c.p != '.') return Fail(c, "expected '.' in an extended-precision field");
  ++c.p;
  while (c.p < c.end && IsDigit(*c.p)) {
    m = m * 10 + static_cast<uint64_t>(*c.p - '0');
    ++c.p;
    if (++nf > 9) return Fail(c, "too many decimals in an extended-precision field");
  }
  if (c.p == c.end) return kNeedMore;
  if (nf == 0) return Fail(c, "expected a decimal digit");
  if (*c.p != 'E' && *c.p != 'e') return Fail(c, "expected 'E' in an extended-precision field");
  ++c.p;
  if (c.p == c.end) return kNeedMore;
  bool eneg = false;
  if (*c.p == '-' || *c.p == '+') {
    eneg = *c.p == '-';
    ++c.p;
  } else {
    return Fail(c, "expected the exponent sign");
  }
  int e = 0, ne = 0;
  while (c.p < c.end && IsDigit(*c.p)) {
    e = e * 10 + (*c.p - '0');
    ++c.p;
    if (++ne > 3) return Fail(c, "too many exponent digits");
  }
  if (c.p == c.end) return kNeedMore;
  if (ne == 0) return Fail(c, "expected an exponent digit");
  if (!IsTerminator(*c.p)) return Fail(c, "expected a blank after a number");
  int k = (eneg ? -e : e) - nf;
  double v;
  if (k >= 0 && k <= 22) {
    v = static_cast<double>(m) * kPow10[k];
  } else if (k < 0 && k >= -22) {
    v = static_cast<double>(m) / kPow10[-k];
  } else {
    char buf[48];
    size_t len = static_cast<size_t>(c.p - start);
    std::memcpy(buf, start, len);
    buf[len] = '\0';
    v = std::fabs(std::strtod(buf, nullptr));
  }
  *out = neg ? -v : v;
  return kOk;
}

// [spaces] 1..10 digits < 2^32, then a blank/CR/LF.
inline int ReadUnsigned(Cursor& c, uint32_t* out) {
  if (SkipSpaces(c)) return kNeedMore;
  uint64_t v = 0;
  int nd = 0;
  while (c.p < c.end && IsDigit(*c.p)) {
    v = v * 10 + static_cast<uint64_t>(*c.p - '0');
    ++c.p;
    if (++nd > 10) return Fail(c, "more than 10 digits in a counter");
  }
  if (c.p == c.end) return kNeedMore;
  if (nd == 0) return Fail(c, "expected a digit");
  if (!IsTerminator(*c.p)) return Fail(c, "expected a blank after a counter");
  if (v > 0xffffffffull) return Fail(c, "counter exceeds 2^32-1");
  *out = static_cast<uint32_t>(v);
  return kOk;
}

inline int ReadFlag(Cursor& c, char max, int* out) {
  if (SkipSpaces(c)) return kNeedMore;
  if (*c.p < '0' || *c.p > max) return Fail(c, "expected a status digit");
  *out = *c.p - '0';
  ++c.p;
  return kOk;
}

inline int ReadCrLf(Cursor& c) {
  if (SkipSpaces(c)) return kNeedMore;
  if (*c.p == '\n') {
    ++c.p;
    ++c.newlines;
    return kOk;
  }
  if (*c.p != '\r') return Fail(c, "expected CR LF");
  ++c.p;
  if (c.p == c.end) return kNeedMore;
  if (*c.p != '\n') return Fail(c, "expected LF after CR");
  ++c.p;
  ++c.newlines;
  return kOk;
}

// The numbers of one record before conversion.
struct RawRecord {
  int station = 0;
  char error = ' ';
  bool has_pos = false, has_pos_ext = false, has_euler = false, has_euler_ext = false;
  bool has_dcm = false, has_quat = false, has_ts = false, has_fc = false;
  double pos[3], pos_ext[3], euler[3], euler_ext[3], dcm[9];
  double quat[4];  // W X Y Z as printed, times 1e5 (integer-valued)
  double quat_norm2 = 1.0;  // of quat[]
  uint32_t ts = 0, fc = 0;
  int stylus = -1, distortion = -1, sync = -1;
};

// Continuous counter from a 32-bit one: follows the signed 32-bit difference,
// so the 2^32 rollover continues upwards and a reset (Q0) goes back.
struct Unwrapper {
  bool init = false;
  uint32_t prev = 0;
  int64_t value = 0;
  uint64_t Next(uint32_t raw) {
    if (!init) {
      init = true;
      value = raw;
    } else {
      value += static_cast<int32_t>(raw - prev);
      if (value < 0) value = raw;
    }
    prev = raw;
    return static_cast<uint64_t>(value);
  }
};

std::string StationList(uint32_t mask) {
  std::string s;
  for (int st = 0; st < 32; ++st) {
    if (mask & (1u << st)) {
      if (!s.empty()) s += ',';
      s += std::to_string(st);
    }
  }
  return s;
}

}  // namespace

const char* EventKindName(EventKind kind) {
  switch (kind) {
    case EventKind::kBadRecord: return "bad_record";
    case EventKind::kGap: return "gap";
    case EventKind::kDuplicateFrame: return "duplicate";
    case EventKind::kFrameBackwards: return "backwards";
    case EventKind::kIncompleteFrame: return "incomplete_frame";
    case EventKind::kSensorError: return "sensor_error";
  }
  return "?";
}

Status ParserOptions::Check() const {
  CLOSECAP_RETURN_IF_ERROR(CheckItemList(items));
  for (int s : stations)
    if (s < 1 || s > kMaxStation)
      return InvalidArgument("LIBERTY station " + std::to_string(s) + " is not in 1.." +
                             std::to_string(kMaxStation));
  if (!(rate_hz >= 0.0)) return InvalidArgument("rate_hz must be >= 0");
  return Status::Ok();
}

int Stats::StationCount() const { return __builtin_popcount(station_mask); }

double Stats::RateHz() const {
  if (!has_timestamp || last_timestamp_ms <= first_timestamp_ms || frames < 2) return 0.0;
  // Frames between first and last timestamp, counting the missing ones.
  double span_frames = has_frame_count ? static_cast<double>(last_frame - first_frame)
                                       : static_cast<double>(frames + missing_frames - 1);
  return span_frames * 1000.0 / static_cast<double>(last_timestamp_ms - first_timestamp_ms);
}

struct Parser::Impl {
  ParserOptions opt;
  Sink* sink = nullptr;
  Stats stats;
  double metres_per_unit = 0.0254;
  bool items_have_fc = false, items_have_ts = false;
  uint32_t active_mask = 0;  // from options; 0 = learn
  double quat_norm2_min = 0, quat_norm2_max = 0;

  // Streaming state.
  std::string carry;
  uint64_t carry_offset = 0;  // stream offset of carry[0]
  uint64_t line = 1;          // line of the next unconsumed byte
  bool finished = false;

  // Bad region being skipped.
  bool in_bad = false;
  uint64_t bad_start = 0, bad_end = 0, bad_line = 0, bad_fail_offset = 0;
  std::string bad_why;

  // Frame assembly.
  Unwrapper fc_unwrap, ts_unwrap;
  bool frame_open = false;
  Frame frame;
  uint32_t frame_mask = 0;
  int last_station = 0;
  uint64_t frame_key = 0;       // frame count (or timestamp when there is none)
  uint64_t next_index = 0;      // assembled frame index when there is no frame count
  bool in_duplicate = false;    // dropping a repeated frame
  uint64_t duplicate_key = 0;
  std::array<uint64_t, 64> recent{};  // recently closed frame keys
  size_t recent_count = 0;
  uint64_t max_key = 0;
  std::array<uint32_t, kMaxStation + 1> reported_errors{};  // bit per code 'a'..'z'

  Sample sample;  // reused

  std::string Where(uint64_t offset, uint64_t ln) const {
    return opt.source_name + ": byte " + std::to_string(offset) + ", line " + std::to_string(ln) + ": ";
  }

  void Emit(Event&& e) {
    if (sink) sink->OnEvent(e);
  }

  // Tries to read one whole record at `p`. On kOk, `*len` is its size.
  int TryRecord(const char* p, const char* end, RawRecord* r, size_t* len, int* newlines,
                const char** fail_at, const char** why) {
    // Decide from at most kMaxRecordBytes bytes, so that the outcome does not
    // depend on how much of the stream happens to be buffered.
    const bool limited = static_cast<size_t>(end - p) > kMaxRecordBytes;
    if (limited) end = p + kMaxRecordBytes;
    int o = TryRecordIn(p, end, r, len, newlines, fail_at, why);
    if (o == kNeedMore && limited) {
      *fail_at = end;
      *why = "no complete record within 2048 bytes";
      return kFail;
    }
    return o;
  }

  int TryRecordIn(const char* p, const char* end, RawRecord* r, size_t* len, int* newlines,
                  const char** fail_at, const char** why) {
    Cursor c{p, end};
    auto fail = [&](const char* at, const char* w) {
      *fail_at = at;
      *why = w;
      return kFail;
    };
    // Header: 2 station digits, then either command letter + error + blank (5
    // bytes) or error + blank (4 bytes).
    if (end - p < 2) {
      if (p < end && !IsDigit(p[0])) return fail(p, "expected a station number");
      return kNeedMore;
    }
    if (!IsDigit(p[0]) || !IsDigit(p[1])) return fail(p, "expected a station number");
    int station = (p[0] - '0') * 10 + (p[1] - '0');
    if (station < 1 || station > kMaxStation) return fail(p, "station number out of range 1..16");
    if (end - p < 3) return kNeedMore;
    const char* q = p + 2;
    if (*q >= 'A' && *q <= 'Z') ++q;  // 5-byte header: command letter
    if (q + 2 > end) return kNeedMore;
    char err = q[0];
    if (!(err == ' ' || (err >= 'a' && err <= 'z'))) return fail(q, "expected the error indicator");
    if (q[1] != ' ') return fail(q + 1, "expected a blank after the header");
    c.p = q + 2;
    r->station = station;
    r->error = err;
    r->has_pos = r->has_pos_ext = r->has_euler = r->has_euler_ext = false;
    r->has_dcm = r->has_quat = r->has_ts = r->has_fc = false;
    int o = kOk;
    for (int item : opt.items) {
      switch (item) {
        case kItemSpace:
          if (c.p < c.end && *c.p == ' ') ++c.p;
          break;
        case kItemCrLf: o = ReadCrLf(c); break;
        case kItemPosition:
          for (int i = 0; i < 3 && o == kOk; ++i) o = ReadFixed(c, 3, &r->pos[i]);
          r->has_pos = true;
          break;
        case kItemPositionExt:
          for (int i = 0; i < 3 && o == kOk; ++i) o = ReadExtended(c, &r->pos_ext[i]);
          r->has_pos_ext = true;
          break;
        case kItemEuler:
          for (int i = 0; i < 3 && o == kOk; ++i) o = ReadFixed(c, 3, &r->euler[i]);
          r->has_euler = true;
          break;
        case kItemEulerExt:
          for (int i = 0; i < 3 && o == kOk; ++i) o = ReadExtended(c, &r->euler_ext[i]);
          r->has_euler_ext = true;
          break;
        case kItemDirectionCosines:
          for (int row = 0; row < 3 && o == kOk; ++row) {
            for (int i = 0; i < 3 && o == kOk; ++i) o = ReadFixed(c, 5, &r->dcm[row * 3 + i]);
            if (o == kOk) o = ReadCrLf(c);
          }
          r->has_dcm = true;
          break;
        case kItemQuaternion:
          for (int i = 0; i < 4 && o == kOk; ++i) o = ReadFixed(c, 5, &r->quat[i]);
          r->has_quat = true;
          break;
        case kItemTimestamp:
          o = ReadUnsigned(c, &r->ts);
          r->has_ts = true;
          break;
        case kItemFrameCount:
          o = ReadUnsigned(c, &r->fc);
          r->has_fc = true;
          break;
        case kItemStylus: o = ReadFlag(c, '1', &r->stylus); break;
        case kItemDistortion: o = ReadFlag(c, '2', &r->distortion); break;
        case kItemSync: o = ReadFlag(c, '1', &r->sync); break;
        default: break;
      }
      if (o != kOk) break;
    }
    if (o == kNeedMore) return kNeedMore;
    if (o == kFail) return fail(c.p, c.why);
    if (r->has_pos) Scale<3>(r->pos, 1e3);
    if (r->has_euler) Scale<3>(r->euler, 1e3);
    // The quaternion stays unscaled (digits x 1e5): only its direction is used,
    // so normalising skips four divisions on the critical path.
    if (r->has_dcm) Scale<9>(r->dcm, 1e5);
    // Plausibility: catches corrupt digits that still look like numbers.
    if (r->has_quat) {
      r->quat_norm2 = r->quat[0] * r->quat[0] + r->quat[1] * r->quat[1] + r->quat[2] * r->quat[2] +
                      r->quat[3] * r->quat[3];
      // |n - 1| <= tol  <=>  (1 - tol)^2 <= n^2 <= (1 + tol)^2 (bounds scaled by 1e10)
      if (opt.quaternion_norm_tolerance > 0 && (r->quat_norm2 < quat_norm2_min || r->quat_norm2 > quat_norm2_max))
        return fail(p, "quaternion is not of unit norm");
      if (!(r->quat_norm2 > 0)) return fail(p, "quaternion is zero");
    }
    if (r->has_dcm && opt.quaternion_norm_tolerance > 0) {
      for (int row = 0; row < 3; ++row) {
        const double* v = &r->dcm[row * 3];
        double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (std::fabs(n - 1.0) > opt.quaternion_norm_tolerance)
          return fail(p, "direction cosine row is not of unit norm");
      }
    }
    const double* eu = r->has_euler_ext ? r->euler_ext : (r->has_euler ? r->euler : nullptr);
    if (eu && (std::fabs(eu[0]) > 180.001 || std::fabs(eu[1]) > 90.001 || std::fabs(eu[2]) > 180.001))
      return fail(p, "Euler angle out of range");
    *len = static_cast<size_t>(c.p - p);
    *newlines = c.newlines;
    return kOk;
  }

  void CloseBad() {
    if (!in_bad) return;
    in_bad = false;
    ++stats.bad_records;
    uint64_t len = bad_end - bad_start;
    stats.bad_bytes += len;
    Event e;
    e.kind = EventKind::kBadRecord;
    e.byte_offset = bad_start;
    e.line = bad_line;
    e.length = len;
    e.message = Where(bad_start, bad_line) + "corrupt or truncated record skipped (" +
                std::to_string(len) + " bytes): " + bad_why + " at byte " +
                std::to_string(bad_fail_offset);
    Emit(std::move(e));
  }

  void RememberKey(uint64_t key) {
    recent[recent_count % recent.size()] = key;
    ++recent_count;
  }
  bool Recent(uint64_t key) const {
    size_t n = std::min(recent_count, recent.size());
    for (size_t i = 0; i < n; ++i)
      if (recent[i] == key) return true;
    return false;
  }

  void CloseFrame() {
    if (!frame_open) return;
    frame_open = false;
    ++stats.frames;
    uint32_t active = active_mask ? active_mask : stats.station_mask;
    uint32_t missing = active & ~frame_mask;
    frame.missing_stations.clear();
    if (missing) {
      for (int st = 1; st <= kMaxStation; ++st)
        if (missing & (1u << st)) frame.missing_stations.push_back(st);
      ++stats.incomplete_frames;
      const Sample& first = frame.samples.front();
      Event e;
      e.kind = EventKind::kIncompleteFrame;
      e.byte_offset = first.byte_offset;
      e.line = first.line;
      e.frame_first = e.frame_last = frame.frame;
      e.message = Where(first.byte_offset, first.line) + "incomplete frame " +
                  std::to_string(frame.frame) + ": missing station(s) " + StationList(missing);
      Emit(std::move(e));
    }
    if (sink) sink->OnFrame(frame);
    RememberKey(frame_key);
  }

  void OpenFrame(uint64_t key, const Sample& s) {
    frame_open = true;
    frame_key = key;
    frame_mask = 0;
    frame.samples.clear();
    frame.frame = s.frame;
    frame.has_timestamp = s.has_timestamp;
    frame.timestamp_ms = s.timestamp_ms;
    if (key > max_key || stats.frames == 0) max_key = key;
  }

  void ReportDuplicate(uint64_t key, const Sample& s) {
    if (in_duplicate && duplicate_key == key) return;
    in_duplicate = true;
    duplicate_key = key;
    ++stats.duplicate_frames;
    Event e;
    e.kind = EventKind::kDuplicateFrame;
    e.byte_offset = s.byte_offset;
    e.line = s.line;
    e.frame_first = e.frame_last = s.frame;
    e.station = s.station;
    e.message = Where(s.byte_offset, s.line) + "duplicate frame " + std::to_string(s.frame) +
                (items_have_fc ? "" : " (same timestamp " + std::to_string(s.timestamp_ms) + " ms)") +
                " seen again; its records are dropped";
    Emit(std::move(e));
  }

  void ReportGap(uint64_t first_missing, uint64_t last_missing, uint64_t prev, uint64_t next,
                 const Sample& s, bool estimated) {
    ++stats.gaps;
    uint64_t n = last_missing - first_missing + 1;
    stats.missing_frames += n;
    Event e;
    e.kind = EventKind::kGap;
    e.byte_offset = s.byte_offset;
    e.line = s.line;
    e.frame_first = first_missing;
    e.frame_last = last_missing;
    e.message = Where(s.byte_offset, s.line) + "gap: " + std::to_string(n) + " frame(s) missing" +
                (estimated ? " (estimated from timestamps)" : "") + " between frame " +
                std::to_string(prev) + " and frame " + std::to_string(next);
    if (!estimated)
      e.message += " (frames " + std::to_string(first_missing) + "-" + std::to_string(last_missing) + ")";
    Emit(std::move(e));
  }

  // Builds the sample, assigns it to a frame and delivers it.
  void OnRecord(const RawRecord& r, uint64_t offset, uint32_t length, uint64_t ln) {
    Sample& s = sample;
    s.byte_length = length;
    s.station = r.station;
    s.error = r.error;
    s.byte_offset = offset;
    s.line = ln;
    s.duplicate = false;
    s.has_timestamp = r.has_ts;
    if (r.has_ts) s.timestamp_ms = ts_unwrap.Next(r.ts);
    s.has_position = r.has_pos || r.has_pos_ext;
    if (r.has_pos_ext)
      s.position_m = Vec3(r.pos_ext[0], r.pos_ext[1], r.pos_ext[2]) * metres_per_unit;
    else if (r.has_pos)
      s.position_m = Vec3(r.pos[0], r.pos[1], r.pos[2]) * metres_per_unit;
    s.has_euler = r.has_euler || r.has_euler_ext;
    if (r.has_euler_ext)
      s.euler_deg = Vec3(r.euler_ext[0], r.euler_ext[1], r.euler_ext[2]);
    else if (r.has_euler)
      s.euler_deg = Vec3(r.euler[0], r.euler[1], r.euler[2]);
    s.has_orientation = true;
    if (r.has_quat) {
      // 1/|q| with |q| = 1 + O(1e-5) for a printed unit quaternion: a short
      // series is exact to < 1e-16 and avoids the sqrt + divide latency.
      const double e = r.quat_norm2 * 1e-10 - 1.0;
      const double inv = std::fabs(e) < 1e-4
                             ? 1.0 + e * (-0.5 + e * (0.375 + e * -0.3125))
                             : 1e5 / std::sqrt(r.quat_norm2);
      const double sc = inv * 1e-5;
      s.orientation = Quat(r.quat[0] * sc, r.quat[1] * sc, r.quat[2] * sc, r.quat[3] * sc);
    } else if (r.has_dcm) {
      Mat3 m;  // printed row k = sensor axis k = column k
      for (int k = 0; k < 3; ++k) m.col(k) = Vec3(r.dcm[k * 3], r.dcm[k * 3 + 1], r.dcm[k * 3 + 2]);
      s.orientation = Quat(m).normalized();
    } else if (s.has_euler) {
      s.orientation = QuatFromAzElRollDeg(s.euler_deg[0], s.euler_deg[1], s.euler_deg[2]);
    } else {
      s.has_orientation = false;
      s.orientation = Quat::Identity();
    }
    s.stylus = r.stylus;
    s.distortion = r.distortion;
    s.sync = r.sync;

    ++stats.records;
    uint32_t bit = 1u << r.station;
    stats.station_mask |= bit;
    if (r.error != ' ') {
      ++stats.sensor_error_records;
      uint32_t code = 1u << (r.error - 'a');
      if (!(reported_errors[r.station] & code)) {
        reported_errors[r.station] |= code;
        Event e;
        e.kind = EventKind::kSensorError;
        e.byte_offset = offset;
        e.line = ln;
        e.station = r.station;
        e.message = Where(offset, ln) + "station " + std::to_string(r.station) +
                    " reports error code '" + std::string(1, r.error) + "' (first occurrence)";
        Emit(std::move(e));
      }
    }

    bool duplicate = false;
    if (r.has_fc) {
      uint64_t fc = fc_unwrap.Next(r.fc);
      s.frame = fc;
      if (!frame_open) {
        OpenFrame(fc, s);
      } else if (fc == frame_key) {
        if (frame_mask & bit) duplicate = true;
      } else if (fc > frame_key) {
        if (in_duplicate && fc <= max_key) {
          duplicate = true;  // still inside a repeated block
        } else {
          uint64_t prev = std::max(frame_key, max_key);
          CloseFrame();
          in_duplicate = false;
          if (fc > prev + 1) ReportGap(prev + 1, fc - 1, prev, fc, s, false);
          OpenFrame(fc, s);
        }
      } else {  // fc < frame_key
        if (Recent(fc)) {
          duplicate = true;
        } else {
          ++stats.backwards;
          Event e;
          e.kind = EventKind::kFrameBackwards;
          e.byte_offset = offset;
          e.line = ln;
          e.frame_first = fc;
          e.frame_last = frame_key;
          e.message = Where(offset, ln) + "frame count went back from " + std::to_string(frame_key) +
                      " to " + std::to_string(fc) + " (device reset?)";
          Emit(std::move(e));
          CloseFrame();
          in_duplicate = false;
          max_key = fc;
          recent_count = 0;
          OpenFrame(fc, s);
          max_key = fc;
        }
      }
    } else {
      // No frame count: a frame ends when the station number does not increase.
      bool new_frame = !frame_open || r.station <= last_station || (frame_mask & bit);
      if (new_frame && frame_open && r.has_ts && s.timestamp_ms <= frame.timestamp_ms) {
        duplicate = true;  // same timestamp printed again
      } else if (in_duplicate && r.has_ts && s.timestamp_ms == duplicate_key) {
        duplicate = true;
      } else if (new_frame) {
        uint64_t prev_index = next_index == 0 ? 0 : next_index - 1;
        bool had = frame_open;
        uint64_t prev_ts = frame.timestamp_ms;
        CloseFrame();
        in_duplicate = false;
        s.frame = next_index++;
        if (had && r.has_ts && opt.rate_hz > 0) {
          double period = 1000.0 / opt.rate_hz;
          double dt = static_cast<double>(s.timestamp_ms - prev_ts);
          if (dt > 1.5 * period) {
            uint64_t missing = static_cast<uint64_t>(std::llround(dt / period)) - 1;
            if (missing >= 1) {
              // Renumber so that frame indices keep counting the missing frames.
              s.frame = prev_index + missing + 1;
              next_index = s.frame + 1;
              ReportGap(prev_index + 1, prev_index + missing, prev_index, s.frame, s, true);
            }
          }
        }
        OpenFrame(r.has_ts ? s.timestamp_ms : s.frame, s);
      } else {
        s.frame = frame.frame;
      }
      if (duplicate) s.frame = frame.frame;
    }

    if (duplicate) {
      ReportDuplicate(r.has_fc ? s.frame : s.timestamp_ms, s);
      --stats.records;  // counted separately
      if (opt.emit_duplicates && sink) {
        s.duplicate = true;
        sink->OnSample(s);
      }
      return;
    }
    if (!r.has_fc) in_duplicate = false;
    frame_mask |= bit;
    last_station = r.station;
    frame.samples.push_back(s);

    if (r.has_fc) {
      if (!stats.has_frame_count) {
        stats.has_frame_count = true;
        stats.first_frame = s.frame;
      }
      stats.last_frame = std::max(stats.last_frame, s.frame);
    }
    if (r.has_ts) {
      if (!stats.has_timestamp) {
        stats.has_timestamp = true;
        stats.first_timestamp_ms = s.timestamp_ms;
      }
      stats.last_timestamp_ms = std::max(stats.last_timestamp_ms, s.timestamp_ms);
    }
    if (sink) sink->OnSample(s);
  }

  // Parses buf[0, n) (stream offset `base`); returns the bytes consumed. Stops
  // early only at an undecidable record near the end (unless `final`).
  size_t ParseSpan(const char* buf, size_t n, uint64_t base, bool final) {
    const char* p = buf;
    const char* end = buf + n;
    RawRecord r;
    while (p < end) {
      char ch = *p;
      if (ch == ' ' || ch == '\r' || ch == '\n') {
        if (ch == '\n') ++line;
        ++p;
        continue;
      }
      size_t len = 0;
      int nl = 0;
      const char* fail_at = nullptr;
      const char* why = nullptr;
      int o = TryRecord(p, end, &r, &len, &nl, &fail_at, &why);
      if (o == kNeedMore) {
        if (!final) break;
        o = kFail;
        fail_at = end;
        why = "record truncated by the end of the stream";
      }
      uint64_t off = base + static_cast<uint64_t>(p - buf);
      if (o == kOk) {
        CloseBad();
        OnRecord(r, off, static_cast<uint32_t>(len), line);
        line += static_cast<uint64_t>(nl);
        p += len;
        continue;
      }
      if (!in_bad) {
        in_bad = true;
        bad_start = off;
        bad_line = line;
        bad_why = why ? why : "unexpected byte";
        bad_fail_offset = base + static_cast<uint64_t>(fail_at - buf);
      }
      bad_end = off + 1;
      ++p;
    }
    return static_cast<size_t>(p - buf);
  }

  void Feed(const char* data, size_t n) {
    uint64_t base = stats.bytes;
    stats.bytes += n;
    size_t pos = 0;
    while (!carry.empty() && pos < n) {
      size_t take = std::min(n - pos, kCarryStep);
      carry.append(data + pos, take);
      pos += take;
      size_t used = ParseSpan(carry.data(), carry.size(), carry_offset, false);
      carry.erase(0, used);
      carry_offset += used;
    }
    if (carry.empty() && pos < n) {
      uint64_t off = base + pos;
      size_t used = ParseSpan(data + pos, n - pos, off, false);
      carry.assign(data + pos + used, n - pos - used);
      carry_offset = off + used;
    }
  }

  void Finish() {
    if (finished) return;
    finished = true;
    ParseSpan(carry.data(), carry.size(), carry_offset, true);
    carry.clear();
    CloseBad();
    CloseFrame();
  }
};

Parser::Parser(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Parser::~Parser() = default;

Result<std::unique_ptr<Parser>> Parser::Create(const ParserOptions& options, Sink* sink) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  auto impl = std::make_unique<Impl>();
  impl->opt = options;
  impl->sink = sink;
  impl->metres_per_unit = MetresPerUnit(options.units);
  for (int it : options.items) {
    if (it == kItemFrameCount) impl->items_have_fc = true;
    if (it == kItemTimestamp) impl->items_have_ts = true;
  }
  for (int s : options.stations) impl->active_mask |= 1u << s;
  const double tol = options.quaternion_norm_tolerance;
  impl->quat_norm2_min = (tol < 1 ? (1 - tol) * (1 - tol) : 0.0) * 1e10;
  impl->quat_norm2_max = (1 + tol) * (1 + tol) * 1e10;
  impl->frame.samples.reserve(kMaxStation);
  return std::unique_ptr<Parser>(new Parser(std::move(impl)));
}

void Parser::Feed(const char* data, size_t size) {
  if (!impl_->finished) impl_->Feed(data, size);
}
void Parser::Finish() { impl_->Finish(); }
const Stats& Parser::stats() const { return impl_->stats; }
const ParserOptions& Parser::options() const { return impl_->opt; }

Result<Stats> ParseFile(const std::filesystem::path& path, ParserOptions options, Sink* sink,
                        size_t chunk_bytes) {
  if (options.source_name == "<stream>") options.source_name = path.string();
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return NotFound("cannot open LIBERTY recording " + path.string() + ": " + std::strerror(errno));
  CLOSECAP_ASSIGN_OR_RETURN(std::unique_ptr<Parser> parser, Parser::Create(options, sink));
  std::string buf(std::max<size_t>(chunk_bytes, 1), '\0');
  for (;;) {
    size_t n = std::fread(buf.data(), 1, buf.size(), f);
    if (n > 0) parser->Feed(buf.data(), n);
    if (n < buf.size()) {
      if (std::ferror(f)) {
        std::fclose(f);
        return IoError("read error in " + path.string() + " after byte " +
                       std::to_string(parser->stats().bytes));
      }
      break;
    }
  }
  std::fclose(f);
  parser->Finish();
  return parser->stats();
}

std::string SummaryText(const Stats& s, const ParserOptions& options) {
  char rate[32];
  std::snprintf(rate, sizeof(rate), "%.2f", s.RateHz());
  std::string t = options.source_name + ": " + std::to_string(s.bytes) + " bytes, items " +
                  ItemListToString(options.items) + " (" + UnitsName(options.units) + "), " +
                  std::to_string(s.frames) + " frames, " + std::to_string(s.records) + " records, " +
                  std::to_string(s.StationCount()) + " stations [" + StationList(s.station_mask) +
                  "], rate " + rate + " Hz";
  if (s.has_frame_count)
    t += ", frame count " + std::to_string(s.first_frame) + "-" + std::to_string(s.last_frame);
  t += "; " + std::to_string(s.gaps) + " gap(s) (" + std::to_string(s.missing_frames) +
       " missing frames), " + std::to_string(s.duplicate_frames) + " duplicate frame(s), " +
       std::to_string(s.backwards) + " backwards jump(s), " + std::to_string(s.incomplete_frames) +
       " incomplete frame(s), " + std::to_string(s.bad_records) + " bad record(s) (" +
       std::to_string(s.bad_bytes) + " bytes), " + std::to_string(s.sensor_error_records) +
       " record(s) with a sensor error code";
  return t;
}

}  // namespace closecap::liberty

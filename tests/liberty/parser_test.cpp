// Streaming parser: round trips through the formatter, chunk-split invariance,
// rollover, gaps, duplicates and corrupt streams (every fault reported, no good
// record lost).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <set>

#include "pipeline/liberty/liberty_format.h"
#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/liberty/liberty_synthetic.h"

namespace closecap::liberty {
namespace {

struct CollectSink : Sink {
  std::vector<Sample> samples;
  std::vector<Frame> frames;
  std::vector<Event> events;
  void OnSample(const Sample& s) override { samples.push_back(s); }
  void OnFrame(const Frame& f) override { frames.push_back(f); }
  void OnEvent(const Event& e) override { events.push_back(e); }
  size_t Count(EventKind k) const {
    size_t n = 0;
    for (const Event& e : events) n += e.kind == k;
    return n;
  }
};

// Parses `data` fed in pieces of `chunk` bytes (0 = whole buffer at once).
CollectSink Parse(const std::string& data, const ParserOptions& opt, size_t chunk = 0,
                  Stats* stats = nullptr) {
  CollectSink sink;
  auto parser = Parser::Create(opt, &sink);
  EXPECT_TRUE(parser.ok()) << parser.status().ToString();
  if (!parser.ok()) return sink;
  if (chunk == 0) {
    (*parser)->Feed(data);
  } else {
    for (size_t i = 0; i < data.size(); i += chunk)
      (*parser)->Feed(data.data() + i, std::min(chunk, data.size() - i));
  }
  (*parser)->Finish();
  if (stats) *stats = (*parser)->stats();
  return sink;
}

// The double the parser must produce for a value printed as "%.<decimals>f".
double Printed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return std::strtod(buf, nullptr);
}
double PrintedExt(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6E", v);
  return std::strtod(buf, nullptr);
}

ParserOptions OptionsFor(const Format& f) {
  ParserOptions o;
  o.items = f.items;
  o.units = f.units;
  return o;
}

// Every item, alone (with and without a trailing CR LF) and all together, both
// headers, both units: the parsed values equal the printed ones exactly.
TEST(LibertyParser, RoundTripEveryItemHeaderAndUnits) {
  std::vector<std::vector<int>> lists;
  for (int item = 0; item <= kMaxItem; ++item) {
    lists.push_back({item, 1});
    if (item != 1) lists.push_back({item});  // records run together
  }
  lists.push_back({0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 1});
  lists.push_back({2, 7, 8, 9, 1});
  lists.push_back({9, 8, 12, 11, 10, 7, 6, 5, 4, 3, 2});  // no CR LF, reversed
  SyntheticStreamOptions so;
  so.stations = {1, 2, 5, 16};
  so.frames = 60;
  so.first_frame_count = 1000;
  so.first_timestamp_ms = 5000;
  int checked_lists = 0;
  for (const auto& items : lists) {
    for (HeaderStyle h : {HeaderStyle::kFiveByte, HeaderStyle::kFourByte}) {
      for (Units u : {Units::kInches, Units::kCentimetres}) {
        Format f;
        f.items = items;
        f.units = u;
        f.header = h;
        f.command_letter = 'C';
        std::string data = SyntheticStream(f, so);
        Stats st;
        CollectSink sink = Parse(data, OptionsFor(f), 0, &st);
        SCOPED_TRACE("items " + ItemListToString(items) + (h == HeaderStyle::kFiveByte ? " 5-byte " : " 4-byte ") +
                     UnitsName(u));
        ASSERT_TRUE(sink.events.empty()) << sink.events[0].message;
        ASSERT_EQ(sink.samples.size(), so.stations.size() * so.frames);
        auto has = [&](int it) { return std::find(items.begin(), items.end(), it) != items.end(); };
        for (size_t i = 0; i < sink.samples.size(); ++i) {
          const Sample& s = sink.samples[i];
          const StationState t = SyntheticFrame(so, static_cast<int>(i / so.stations.size()))[i % so.stations.size()];
          ASSERT_EQ(s.station, t.station);
          const double mpu = MetresPerUnit(u);
          if (has(3)) {
            for (int k = 0; k < 3; ++k) EXPECT_EQ(s.position_m[k], PrintedExt(t.position_m[k] / mpu) * mpu);
          } else if (has(2)) {
            for (int k = 0; k < 3; ++k) EXPECT_EQ(s.position_m[k], Printed(t.position_m[k] / mpu, 3) * mpu);
          } else {
            EXPECT_FALSE(s.has_position);
          }
          Vec3 e = AzElRollDegFromQuat(t.orientation);
          if (has(7)) {
            Quat q(Printed(t.orientation.w(), 5), Printed(t.orientation.x(), 5), Printed(t.orientation.y(), 5),
                   Printed(t.orientation.z(), 5));
            EXPECT_NEAR((s.orientation.coeffs() - q.normalized().coeffs()).norm(), 0.0, 1e-15);
          } else if (has(6)) {
            EXPECT_LT(RotationErrorDeg(s.orientation, t.orientation), 2e-3);
          } else if (has(5) || has(4)) {
            EXPECT_LT(RotationErrorDeg(s.orientation, t.orientation), has(5) ? 1e-4 : 2e-3);
          } else {
            EXPECT_FALSE(s.has_orientation);
          }
          if (has(5)) {
            for (int k = 0; k < 3; ++k) EXPECT_EQ(s.euler_deg[k], PrintedExt(e[k]));
          } else if (has(4)) {
            for (int k = 0; k < 3; ++k) EXPECT_EQ(s.euler_deg[k], Printed(e[k], 3));
          }
          if (has(8)) {
            EXPECT_EQ(s.timestamp_ms, t.timestamp_ms);
          }
          if (has(9)) {
            EXPECT_EQ(s.frame, t.frame_count);
          } else {
            EXPECT_EQ(s.frame, i / so.stations.size());
          }
          EXPECT_EQ(s.stylus, has(10) ? t.stylus : -1);
          EXPECT_EQ(s.distortion, has(11) ? t.distortion : -1);
          EXPECT_EQ(s.sync, has(12) ? t.sync : -1);
        }
        EXPECT_EQ(st.frames, static_cast<uint64_t>(so.frames));
        EXPECT_EQ(st.StationCount(), 4);
        ++checked_lists;
      }
    }
  }
  EXPECT_EQ(checked_lists, static_cast<int>(lists.size()) * 4);
}

// The manual's getting-started example: 4-byte header, 7-wide fields, no item 1 at the end.
TEST(LibertyParser, ManualExampleLine) {
  ParserOptions o;
  o.items = {2, 4, 1};
  o.units = Units::kInches;
  std::string line = "01   16.082  -0.387   0.713   3.051   1.126  -0.674\r\n";
  CollectSink sink = Parse(line + line, o);
  ASSERT_EQ(sink.samples.size(), 2u);
  EXPECT_EQ(sink.samples[0].position_m[0], 16.082 * 0.0254);
  EXPECT_EQ(sink.samples[0].position_m[1], -0.387 * 0.0254);
  EXPECT_EQ(sink.samples[0].euler_deg[2], -0.674);
  EXPECT_EQ(sink.samples[1].byte_offset, line.size());
  EXPECT_EQ(sink.samples[1].line, 2u);
  EXPECT_EQ(sink.samples[1].frame, 1u);
  EXPECT_TRUE(sink.events.empty());
}

std::string CorruptibleStream(Format* f, SyntheticStreamOptions* so) {
  f->items = {2, 7, 6, 8, 9, 10, 1};
  f->units = Units::kCentimetres;
  so->stations = {1, 2, 3, 4};
  so->frames = 500;
  return SyntheticStream(*f, *so);
}

// Same samples and events whatever the chunking (byte by byte, odd sizes, whole).
TEST(LibertyParser, ChunkSplitInvariance) {
  Format f;
  SyntheticStreamOptions so;
  std::string data = CorruptibleStream(&f, &so);
  // Some damage so that resynchronisation is exercised across splits too.
  data.insert(1000, "garbage!#");
  data[5003] = 'x';
  data.insert(20000, std::string(3000, ' ') + "01");  // long blank run inside a fake record
  data.resize(data.size() - 17);                       // truncated last record
  ParserOptions o = OptionsFor(f);
  CollectSink whole = Parse(data, o, 0);
  ASSERT_GE(whole.Count(EventKind::kBadRecord), 4u);
  for (size_t chunk : {1, 2, 3, 7, 64, 999, 4096, 65536}) {
    CollectSink part = Parse(data, o, chunk);
    SCOPED_TRACE("chunk " + std::to_string(chunk));
    ASSERT_EQ(part.samples.size(), whole.samples.size());
    for (size_t i = 0; i < whole.samples.size(); ++i) {
      const Sample &a = whole.samples[i], &b = part.samples[i];
      ASSERT_EQ(a.byte_offset, b.byte_offset);
      ASSERT_EQ(a.line, b.line);
      ASSERT_EQ(a.frame, b.frame);
      ASSERT_EQ(a.station, b.station);
      ASSERT_EQ(a.timestamp_ms, b.timestamp_ms);
      ASSERT_EQ(a.position_m, b.position_m);
      ASSERT_EQ(a.orientation.coeffs(), b.orientation.coeffs());
    }
    ASSERT_EQ(part.events.size(), whole.events.size());
    for (size_t i = 0; i < whole.events.size(); ++i) ASSERT_EQ(part.events[i].message, whole.events[i].message);
    ASSERT_EQ(part.frames.size(), whole.frames.size());
  }
}

TEST(LibertyParser, RolloverOfFrameCountAndTimestamp) {
  Format f;
  f.items = {2, 7, 8, 9, 1};
  SyntheticStreamOptions so;
  so.stations = {1, 3};
  so.frames = 100;
  so.first_frame_count = 0xffffffffu - 49;  // wraps after 50 frames
  so.first_timestamp_ms = 0xffffffffu - 100; // wraps after ~24 frames
  Stats st;
  CollectSink sink = Parse(SyntheticStream(f, so), OptionsFor(f), 0, &st);
  ASSERT_TRUE(sink.events.empty()) << sink.events[0].message;
  ASSERT_EQ(sink.samples.size(), 200u);
  for (size_t i = 0; i < sink.samples.size(); ++i) {
    uint64_t k = i / 2;
    EXPECT_EQ(sink.samples[i].frame, uint64_t{0xffffffffu} - 49 + k);
    EXPECT_EQ(sink.samples[i].timestamp_ms, uint64_t{0xffffffffu} - 100 + static_cast<uint64_t>(std::llround(k * 1000.0 / 240)));
  }
  EXPECT_EQ(sink.samples.back().frame, (uint64_t{1} << 32) + 49);
  EXPECT_EQ(st.frames, 100u);
  EXPECT_NEAR(st.RateHz(), 240.0, 1.0);
}

// Frames removed and repeated: gaps and duplicates reported with frame numbers,
// every other record delivered once.
TEST(LibertyParser, GapsAndDuplicatesWithFrameCount) {
  Format f;
  f.items = {2, 7, 8, 9, 1};
  SyntheticStreamOptions so;
  so.stations = {1, 2, 3};
  so.frames = 200;
  so.first_frame_count = 7;
  std::string data;
  size_t expected_records = 0;
  for (int i = 0; i < so.frames; ++i) {
    std::string fr = FormatFrame(f, SyntheticFrame(so, i));
    if (i >= 50 && i <= 52) continue;   // gap: frame counts 57..59
    if (i == 120) continue;             // gap: frame count 127
    data += fr;
    expected_records += 3;
    if (i == 80) data += fr;            // duplicate frame 87
    if (i == 151) data += FormatFrame(f, SyntheticFrame(so, 150)) + fr;  // block 157,158 repeated
  }
  Stats st;
  CollectSink sink = Parse(data, OptionsFor(f), 0, &st);
  EXPECT_EQ(sink.samples.size(), expected_records);
  std::set<std::pair<uint64_t, int>> unique;
  for (const Sample& s : sink.samples) unique.insert({s.frame, s.station});
  EXPECT_EQ(unique.size(), expected_records);
  std::vector<std::pair<uint64_t, uint64_t>> gaps;
  std::vector<uint64_t> dups;
  for (const Event& e : sink.events) {
    if (e.kind == EventKind::kGap) gaps.push_back({e.frame_first, e.frame_last});
    if (e.kind == EventKind::kDuplicateFrame) dups.push_back(e.frame_first);
    EXPECT_NE(e.kind, EventKind::kBadRecord) << e.message;
    EXPECT_NE(e.kind, EventKind::kIncompleteFrame) << e.message;
  }
  EXPECT_EQ(gaps, (std::vector<std::pair<uint64_t, uint64_t>>{{57, 59}, {127, 127}}));
  EXPECT_EQ(dups, (std::vector<uint64_t>{87, 157, 158}));
  EXPECT_EQ(st.missing_frames, 4u);
  EXPECT_EQ(st.duplicate_frames, 3u);
  EXPECT_EQ(st.frames, 196u);
  bool found = false;
  for (const Event& e : sink.events)
    if (e.kind == EventKind::kGap && e.message.find("gap") != std::string::npos &&
        e.message.find("frames 57-59") != std::string::npos)
      found = true;
  EXPECT_TRUE(found);
}

// Without a frame count: gaps from the timestamps, duplicates by equal timestamps,
// missing stations reported as incomplete frames.
TEST(LibertyParser, GapsAndDuplicatesFromTimestampsOnly) {
  Format f;
  f.items = {2, 4, 8, 1};
  SyntheticStreamOptions so;
  so.stations = {1, 2};
  so.frames = 100;
  std::string data;
  for (int i = 0; i < so.frames; ++i) {
    auto st = SyntheticFrame(so, i);
    if (i >= 30 && i < 35) continue;  // 5 frames missing
    if (i == 60) st.erase(st.begin() + 1);  // station 2 missing
    std::string fr = FormatFrame(f, st);
    data += fr;
    if (i == 70) data += fr;
  }
  ParserOptions o = OptionsFor(f);
  o.stations = {1, 2};
  CollectSink sink = Parse(data, o);
  ASSERT_EQ(sink.Count(EventKind::kGap), 1u);
  ASSERT_EQ(sink.Count(EventKind::kDuplicateFrame), 1u);
  ASSERT_EQ(sink.Count(EventKind::kIncompleteFrame), 1u);
  for (const Event& e : sink.events) {
    if (e.kind == EventKind::kGap) {
      EXPECT_EQ(e.frame_first, 30u);
      EXPECT_EQ(e.frame_last, 34u);
    }
    if (e.kind == EventKind::kIncompleteFrame) EXPECT_EQ(e.frame_first, 60u);
    if (e.kind == EventKind::kDuplicateFrame) EXPECT_EQ(e.frame_first, 70u);
  }
  EXPECT_EQ(sink.samples.size(), 95u * 2 - 1);
  // Frame indices count the missing frames, so they stay aligned with time.
  EXPECT_EQ(sink.samples.back().frame, 99u);
}

// Faults injected at known places, one per damaged record, with good records in
// between: each fault is reported (offset inside the reported region), every
// undamaged record comes out with its exact values, and nothing else does.
class CorruptStream : public ::testing::TestWithParam<int> {};

TEST_P(CorruptStream, EveryFaultReportedNoGoodRecordLost) {
  Format f;
  SyntheticStreamOptions so;
  if (GetParam() == 0) {
    f.items = {2, 7, 6, 8, 9, 10, 1};  // item 6 spans lines
    f.units = Units::kCentimetres;
  } else {
    f.items = {9, 2, 4, 7, 11};  // no CR LF: records run together on one line
    f.units = Units::kInches;
    f.header = HeaderStyle::kFourByte;
  }
  so.stations = {1, 2, 3, 4};
  so.frames = 600;
  std::mt19937_64 rng(12345);
  std::string data;
  struct Fault { uint64_t offset; std::string kind; };
  std::vector<Fault> faults;
  std::map<std::pair<uint64_t, int>, std::string> good;  // (frame, station) -> record bytes
  int record_index = 0;
  const char* kinds[] = {"random_bytes", "truncated", "bad_digit", "overwrite"};
  for (int i = 0; i < so.frames; ++i) {
    for (const StationState& s : SyntheticFrame(so, i)) {
      std::string rec = FormatRecord(f, s);
      ++record_index;
      bool damage = record_index % 23 == 0;
      if (!damage) {
        good[{s.frame_count, s.station}] = rec;
        data += rec;
        continue;
      }
      int kind = (record_index / 23) % 4;
      if (kind == 0) {
        // Good record kept; random non-blank bytes inserted before it.
        std::uniform_int_distribution<int> len(1, 40), byte(33, 255);
        std::string junk;
        for (int k = len(rng); k > 0; --k) junk += static_cast<char>(byte(rng));
        faults.push_back({data.size(), kinds[kind]});
        data += junk;
        good[{s.frame_count, s.station}] = rec;
        data += rec;
      } else if (kind == 1) {
        std::uniform_int_distribution<size_t> cut(1, rec.size() - 2);
        faults.push_back({data.size(), kinds[kind]});
        data += rec.substr(0, cut(rng));
      } else if (kind == 2) {
        // A digit replaced by a non-digit.
        std::vector<size_t> digits;
        for (size_t k = 0; k < rec.size(); ++k)
          if (rec[k] >= '0' && rec[k] <= '9') digits.push_back(k);
        size_t at = digits[std::uniform_int_distribution<size_t>(0, digits.size() - 1)(rng)];
        rec[at] = "#x/:"[record_index % 4];
        faults.push_back({data.size() + at, kinds[kind]});
        data += rec;
      } else {
        // 8 random bytes overwrite part of the body.
        size_t at = std::uniform_int_distribution<size_t>(5, rec.size() - 12)(rng);
        for (int k = 0; k < 8; ++k) rec[at + k] = static_cast<char>(std::uniform_int_distribution<int>(33, 126)(rng));
        faults.push_back({data.size() + at, kinds[kind]});
        data += rec;
      }
    }
  }
  ASSERT_GE(faults.size(), 100u);
  Stats st;
  ParserOptions o = OptionsFor(f);
  CollectSink sink = Parse(data, o, 4093, &st);
  std::vector<const Event*> bad;
  for (const Event& e : sink.events)
    if (e.kind == EventKind::kBadRecord) bad.push_back(&e);
  // One report per fault, each containing the fault position.
  ASSERT_EQ(bad.size(), faults.size());
  for (size_t i = 0; i < faults.size(); ++i) {
    SCOPED_TRACE(faults[i].kind + " at " + std::to_string(faults[i].offset) + ": " + bad[i]->message);
    EXPECT_LE(bad[i]->byte_offset, faults[i].offset);
    EXPECT_GT(bad[i]->byte_offset + bad[i]->length, faults[i].offset);
    EXPECT_NE(bad[i]->message.find("byte " + std::to_string(bad[i]->byte_offset)), std::string::npos);
    EXPECT_NE(bad[i]->message.find("line "), std::string::npos);
  }
  // Every good record, exactly, and nothing else.
  ASSERT_EQ(sink.samples.size(), good.size());
  size_t matched = 0;
  for (const Sample& s : sink.samples) {
    auto it = good.find({s.frame, s.station});
    ASSERT_NE(it, good.end()) << "unexpected record frame " << s.frame << " station " << s.station;
    EXPECT_EQ(data.compare(s.byte_offset, it->second.size(), it->second), 0);
    // The record's extent covers its bytes (the trailing blank of a list without CR LF included).
    EXPECT_EQ(s.byte_length, it->second.size());
    matched += 1;
  }
  EXPECT_EQ(matched, good.size());
  EXPECT_EQ(st.bad_records, faults.size());
  // Records that were destroyed leave incomplete frames (3 of 4 fault kinds).
  size_t destroyed = 0;
  for (const Fault& fa : faults) destroyed += fa.kind != "random_bytes";
  EXPECT_EQ(st.incomplete_frames, destroyed);
  EXPECT_EQ(good.size() + destroyed, static_cast<size_t>(so.frames) * so.stations.size());
}

// Field layouts other than the formatter's (printf '+' sign, sign apart from the
// digits, narrower or wider fields) take the general reader; every one must read
// exactly what strtod reads.
TEST(LibertyParser, FieldVariantsEqualStrtod) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> pos(-1500, 1500), unit(-1, 1);
  const char* pos_formats[] = {"%8.3f ", "%+8.3f ", "%7.3f ", "%.3f ", "%10.3f  ", "%08.3f "};
  const char* q_formats[] = {"%8.5f ", "%+8.5f ", "%.5f ", "%9.5f "};
  ParserOptions o;
  o.items = {2, 7, 1};
  o.units = Units::kCentimetres;
  o.quaternion_norm_tolerance = 0;  // random components: not unit quaternions
  for (int i = 0; i < 3000; ++i) {
    const char* pf = pos_formats[i % 6];
    const char* qf = q_formats[i % 4];
    double p[3] = {pos(rng), pos(rng), i % 50 == 0 ? -0.0001 : pos(rng)};
    double q[4] = {unit(rng), unit(rng), unit(rng), 0.5};
    std::string rec = i % 2 ? "07P  " : "07  ";
    char buf[64];
    for (double v : p) {
      std::snprintf(buf, sizeof(buf), pf, v);
      rec += buf;
    }
    for (double v : q) {
      std::snprintf(buf, sizeof(buf), qf, v);
      rec += buf;
    }
    rec += "\r\n";
    CollectSink sink = Parse(rec, o);
    ASSERT_EQ(sink.samples.size(), 1u) << rec;
    for (int k = 0; k < 3; ++k) {
      std::snprintf(buf, sizeof(buf), pf, p[k]);
      ASSERT_EQ(sink.samples[0].position_m[k], std::strtod(buf, nullptr) * 0.01) << rec;
    }
    double qq[4];
    for (int k = 0; k < 4; ++k) {
      std::snprintf(buf, sizeof(buf), qf, q[k]);
      qq[k] = std::strtod(buf, nullptr);
    }
    Quat expect = Quat(qq[0], qq[1], qq[2], qq[3]).normalized();
    ASSERT_NEAR((sink.samples[0].orientation.coeffs() - expect.coeffs()).norm(), 0.0, 1e-15) << rec;
  }
}

// Headers may change style between records; error indicators are delivered and
// reported once per station and code.
TEST(LibertyParser, MixedHeadersAndSensorErrorCodes) {
  Format five, four;
  five.items = four.items = {2, 7, 9, 1};
  four.header = HeaderStyle::kFourByte;
  SyntheticStreamOptions so;
  so.stations = {1, 2};
  so.frames = 20;
  std::string data;
  for (int i = 0; i < so.frames; ++i) {
    auto st = SyntheticFrame(so, i);
    if (i >= 5 && i < 8) st[1].error = 'e';
    data += FormatRecord(i % 2 ? five : four, st[0]) + FormatRecord(i % 2 ? four : five, st[1]);
  }
  Stats stats;
  CollectSink sink = Parse(data, OptionsFor(five), 0, &stats);
  ASSERT_EQ(sink.samples.size(), 40u);
  ASSERT_EQ(sink.Count(EventKind::kSensorError), 1u);
  EXPECT_NE(sink.events[0].message.find("station 2 reports error code 'e'"), std::string::npos);
  EXPECT_EQ(stats.sensor_error_records, 3u);
  EXPECT_EQ(sink.samples[11].error, 'e');
  EXPECT_EQ(sink.samples[10].error, ' ');
  ASSERT_EQ(sink.frames.size(), 20u);
  EXPECT_EQ(sink.frames[3].samples.size(), 2u);
  EXPECT_TRUE(sink.frames[3].missing_stations.empty());
}

INSTANTIATE_TEST_SUITE_P(LibertyParser, CorruptStream, ::testing::Values(0, 1));

// Randomly mutated streams (byte flips, insertions, deletions) for several item
// lists: never a crash, every byte accounted for, and the same output for every
// chunking.
TEST(LibertyParser, MutatedStreamsAreChunkInvariant) {
  const std::vector<std::vector<int>> lists = {{2, 7, 8, 9, 1}, {6, 3, 5, 1}, {9, 2, 10, 11, 12}};
  for (int seed = 0; seed < 30; ++seed) {
    Format f;
    f.items = lists[seed % 3];
    f.header = seed % 2 ? HeaderStyle::kFourByte : HeaderStyle::kFiveByte;
    SyntheticStreamOptions so;
    so.stations = {1, 2, 3};
    so.frames = 40;
    so.seed = static_cast<uint64_t>(seed);
    std::string data = SyntheticStream(f, so);
    std::mt19937_64 rng(static_cast<uint64_t>(seed) + 100);
    for (int k = 0; k < 25; ++k) {
      size_t at = std::uniform_int_distribution<size_t>(0, data.size() - 1)(rng);
      switch (rng() % 3) {
        case 0: data[at] = static_cast<char>(rng()); break;
        case 1: data.insert(at, 1, "0123456789 .-+\r\nEP"[rng() % 18]); break;
        default: data.erase(at, 1 + rng() % 5); break;
      }
    }
    ParserOptions o = OptionsFor(f);
    Stats whole_stats, part_stats;
    CollectSink whole = Parse(data, o, 0, &whole_stats);
    CollectSink part = Parse(data, o, 1 + seed % 7, &part_stats);
    ASSERT_EQ(whole.samples.size(), part.samples.size()) << "seed " << seed;
    for (size_t i = 0; i < whole.samples.size(); ++i) {
      ASSERT_EQ(whole.samples[i].byte_offset, part.samples[i].byte_offset);
      ASSERT_EQ(whole.samples[i].position_m, part.samples[i].position_m);
      ASSERT_EQ(whole.samples[i].orientation.coeffs(), part.samples[i].orientation.coeffs());
    }
    ASSERT_EQ(whole.events.size(), part.events.size()) << "seed " << seed;
    for (size_t i = 0; i < whole.events.size(); ++i) ASSERT_EQ(whole.events[i].message, part.events[i].message);
    EXPECT_GE(whole_stats.bad_records, 1u) << "seed " << seed;
    // 25 mutations damage at most 25 records (plus up to 5 bytes deleted each).
    EXPECT_GE(whole.samples.size(), so.stations.size() * so.frames - 50) << "seed " << seed;
  }
}

TEST(LibertyParser, RandomGarbageNeverCrashesAndStaysBounded) {
  std::mt19937_64 rng(99);
  std::string data(1 << 20, '\0');
  for (char& c : data) c = static_cast<char>(rng());
  ParserOptions o;
  o.items = {2, 7, 8, 9, 1};
  Stats st;
  CollectSink sink = Parse(data, o, 777, &st);
  EXPECT_EQ(st.bytes, data.size());
  EXPECT_GE(st.bad_records, 1u);
  EXPECT_EQ(sink.samples.size(), st.records);
}

TEST(LibertyParser, OptionsAreChecked) {
  ParserOptions o;
  o.items = {2, 14};
  EXPECT_FALSE(Parser::Create(o, nullptr).ok());
  o.items = {2};
  o.stations = {0};
  EXPECT_FALSE(Parser::Create(o, nullptr).ok());
}

}  // namespace
}  // namespace closecap::liberty

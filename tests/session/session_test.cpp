// Round trips and error messages of the raw session formats.
#include "pipeline/session/session.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include "pipeline/fs.h"

namespace cs = closecap::session;

namespace {

cs::Session ExampleSession() {
  cs::Session s;
  s.id = "s01";
  s.date = "2026-12-13T03:00:00Z";
  s.notes = "operator: \"A\"\nsecond line";
  cs::LibertyDevice l;
  l.port = "/dev/ttyUSB0";
  l.identification = "LIBERTY 16 sensor\r\nfirmware 1.0\r\n";
  l.commands = {"F0", "U1", "R4", "O*,2,7,8,9,1", "H*,1,0,0", "Q0", "C"};
  l.stations = {1, 2, 3, 16};
  s.liberty = l;
  cs::KinectDevice k;
  k.source = "replay:/tmp/frames";
  s.kinect = k;
  cs::Recording r;
  r.label = "take_01";
  r.kind = cs::RecordingKind::kObjectScan;
  r.start_host_ns = 123456789012345;
  r.stop_host_ns = 123466789012345;
  r.start_wall_ns = 1797130800000000000;
  r.complete = true;
  r.files = {"liberty/take_01.txt", "liberty/take_01.idx"};
  r.stop_reason = "duration";
  r.liberty_bytes = 987654;
  r.kinect_frames_offered = 300;
  r.kinect_frames_written = 299;
  r.kinect_frames_dropped = 1;
  s.recordings.push_back(r);
  cs::Recording r2;
  r2.label = "t2";
  r2.start_host_ns = 5;
  r2.stations = {1, 2};
  s.recordings.push_back(r2);
  return s;
}

}  // namespace

TEST(SessionYaml, RoundTripKeepsEveryField) {
  cs::Session s = ExampleSession();
  std::string text = cs::FormatSessionYaml(s);
  auto back = cs::ParseSessionYaml(text, "session.yaml");
  ASSERT_TRUE(back.ok()) << back.status().ToString() << "\n" << text;
  EXPECT_EQ(back->id, s.id);
  EXPECT_EQ(back->notes, s.notes);
  ASSERT_TRUE(back->liberty.has_value());
  EXPECT_EQ(back->liberty->identification, s.liberty->identification);
  EXPECT_EQ(back->liberty->commands, s.liberty->commands);
  EXPECT_EQ(back->liberty->items, (std::vector<int>{2, 7, 8, 9, 1}));
  EXPECT_EQ(back->liberty->stations, s.liberty->stations);
  EXPECT_EQ(back->liberty->rate_hz, 240.0);
  EXPECT_EQ(back->liberty->units, "cm");
  ASSERT_TRUE(back->kinect.has_value());
  EXPECT_EQ(back->kinect->source, "replay:/tmp/frames");
  ASSERT_EQ(back->recordings.size(), 2u);
  const auto& r = back->recordings[0];
  EXPECT_EQ(r.label, "take_01");
  EXPECT_EQ(r.kind, cs::RecordingKind::kObjectScan);
  EXPECT_EQ(r.start_host_ns, 123456789012345);
  EXPECT_EQ(r.stop_host_ns, 123466789012345);
  EXPECT_EQ(r.start_wall_ns, 1797130800000000000);
  EXPECT_TRUE(r.complete);
  EXPECT_EQ(r.files, s.recordings[0].files);
  EXPECT_EQ(r.kinect_frames_dropped, 1);
  EXPECT_FALSE(back->recordings[1].complete);
  EXPECT_EQ(back->recordings[1].stations, (std::vector<int>{1, 2}));
  // Deterministic: formatting the parsed session gives the same bytes.
  EXPECT_EQ(cs::FormatSessionYaml(*back), text);
}

TEST(SessionYaml, ErrorsNameFileAndLine) {
  std::string text = cs::FormatSessionYaml(ExampleSession());
  std::string bad = text;
  bad.replace(bad.find("kind: object_scan"), 17, "kind: object_sacn");
  auto r = cs::ParseSessionYaml(bad, "/x/session.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("/x/session.yaml:"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("recordings[0].kind"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("object_sacn"), std::string::npos) << r.status().message();

  bad = text;
  bad.replace(bad.find("units: cm"), 9, "units: mm");
  r = cs::ParseSessionYaml(bad, "s.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("devices.liberty.units"), std::string::npos) << r.status().message();

  r = cs::ParseSessionYaml("format_version: 1\nid: a\nrecordings:\n  - label: a\n    kind: take\n    start_host_ns: 1\n    complete: false\n  - label: a\n    kind: take\n    start_host_ns: 2\n    complete: false\n", "s.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("s.yaml:8"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("duplicate"), std::string::npos);

  r = cs::ParseSessionYaml("format_version: 1\nid: [\n", "s.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("syntax"), std::string::npos);
  r = cs::ParseSessionYaml("format_version: 9\nid: a\n", "s.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("unsupported version 9"), std::string::npos);
  r = cs::ParseSessionYaml("format_version: 1\nid: a\nbogus: 1\n", "s.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("s.yaml:3: bogus: unknown key"), std::string::npos) << r.status().message();
}

TEST(SessionYaml, IntegersAreRangeCheckedNotWrapped) {
  const std::string text = cs::FormatSessionYaml(ExampleSession());
  auto with = [&](const std::string& from, const std::string& to) {
    std::string t = text;
    t.replace(t.find(from), from.size(), to);
    return cs::ParseSessionYaml(t, "s.yaml");
  };
  auto r = with("liberty_bytes: 987654", "liberty_bytes: 99999999999999999999");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("recordings[0].liberty_bytes: 99999999999999999999 is out of range: expected an "
                                      "integer in [0, 9223372036854775807]"),
            std::string::npos) << r.status().message();
  r = with("liberty_bytes: 987654", "liberty_bytes: -5");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("liberty_bytes: -5 is out of range"), std::string::npos) << r.status().message();
  r = with("color_width: 640", "color_width: 4294967936");  // 2^32 + 640
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("devices.kinect.color_width: 4294967936 is out of range: expected an integer in "
                                      "[1, 65535]"),
            std::string::npos) << r.status().message();
  // YAML would read 0640 as octal 416.
  r = with("color_width: 640", "color_width: 0640");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->kinect->color_width, 640);
}

TEST(SessionYaml, WriteIsAtomicAndReadable) {
  closecap::fs::path dir = closecap::fs::temp_directory_path() / ("cc_session_test_" + std::to_string(::getpid()));
  closecap::fs::create_directories(dir);
  ASSERT_TRUE(cs::WriteSessionYaml(cs::SessionYamlPath(dir), ExampleSession()).ok());
  auto back = cs::ReadSessionYaml(cs::SessionYamlPath(dir));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->recordings.size(), 2u);
  auto missing = cs::ReadSessionYaml(dir / "nope.yaml");
  EXPECT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("nope.yaml"), std::string::npos);
  closecap::fs::remove_all(dir);
}

TEST(Idx, RoundTripAndTruncatedTail) {
  std::string text(cs::kIdxHeader);
  std::vector<cs::IdxEntry> in = {{0, 100, 1000}, {57, 200, 1100}, {1000, 200, 1200}};
  for (const auto& e : in) text += cs::FormatIdxEntry(e);
  auto r = cs::ParseIdx(text, "a.idx");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->entries.size(), 3u);
  EXPECT_FALSE(r->truncated_tail);
  EXPECT_EQ(r->entries[2].byte_offset, 1000u);
  EXPECT_EQ(r->entries[1].host_wall_ns, 1100);
  EXPECT_EQ(cs::ChunkOfByte(r->entries, 0), 0);
  EXPECT_EQ(cs::ChunkOfByte(r->entries, 56), 0);
  EXPECT_EQ(cs::ChunkOfByte(r->entries, 57), 1);
  EXPECT_EQ(cs::ChunkOfByte(r->entries, 5000), 2);

  auto cut = cs::ParseIdx(text + "2000 30", "a.idx");  // killed mid-line
  ASSERT_TRUE(cut.ok());
  EXPECT_TRUE(cut->truncated_tail);
  EXPECT_EQ(cut->entries.size(), 3u);
  EXPECT_TRUE(cs::ParseIdx("", "a.idx").ok());
  EXPECT_TRUE(cs::ParseIdx("# closecap-i", "a.idx").ok());

  auto bad = cs::ParseIdx(text + "20 300 1300\n", "a.idx");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("a.idx:5"), std::string::npos) << bad.status().message();
  bad = cs::ParseIdx(text + "2000 x 1300\n", "a.idx");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("a.idx:5"), std::string::npos);
  bad = cs::ParseIdx("0 1 2\n", "a.idx");
  EXPECT_FALSE(bad.ok());
}

TEST(FramesCsv, RoundTripAndErrors) {
  std::vector<cs::FrameRow> rows = {{0, 11, 22, "color/000000.png", "depth/000000.png"},
                                    {2, 33, 44, "color/000002.png", "depth/000002.png"}};
  std::string text(cs::kFramesCsvHeader);
  for (const auto& r : rows) text += cs::FormatFrameRow(r);
  auto back = cs::ParseFramesCsv(text, "frames.csv");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), 2u);
  EXPECT_EQ((*back)[1].index, 2);
  EXPECT_EQ((*back)[1].host_timestamp, 44);
  EXPECT_EQ((*back)[1].depth_file, "depth/000002.png");
  auto bad = cs::ParseFramesCsv(text + "3,1,2,color/x.png\n", "frames.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("frames.csv:4"), std::string::npos) << bad.status().message();
  bad = cs::ParseFramesCsv(text + "1,1,2,color/x.png,depth/x.png\n", "frames.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("does not increase"), std::string::npos);
  bad = cs::ParseFramesCsv("a,b\n", "frames.csv");
  EXPECT_FALSE(bad.ok());
}

TEST(Intrinsics, RoundTripAndCheck) {
  cs::KinectIntrinsics k;
  k.fx = 525.25;
  k.cy = 239.125;
  auto back = cs::ParseIntrinsicsYaml(cs::FormatIntrinsicsYaml(k), "intrinsics.yaml");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->fx, 525.25);
  EXPECT_EQ(back->cy, 239.125);
  EXPECT_EQ(back->depth_scale, 0.001);
  auto bad = cs::ParseIntrinsicsYaml("fx: 1\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\nheight: 480\n", "i.yaml");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("depth_scale: missing"), std::string::npos) << bad.status().message();
  bad = cs::ParseIntrinsicsYaml("fx: -1\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\nheight: 480\ndepth_scale: 0.001\n", "i.yaml");
  EXPECT_FALSE(bad.ok());
}

TEST(Labels, RejectPathLikeLabels) {
  EXPECT_TRUE(cs::CheckLabel("take_01").ok());
  EXPECT_FALSE(cs::CheckLabel("").ok());
  EXPECT_FALSE(cs::CheckLabel("../x").ok());
  EXPECT_FALSE(cs::CheckLabel("a b").ok());
  EXPECT_FALSE(cs::CheckLabel(".hidden").ok());
}

TEST(CheckRecordingFiles, CountersOfCompleteRecordingsAndIncompleteOnes) {
  closecap::fs::path dir = closecap::fs::temp_directory_path() / ("cc_check_rec_" + std::to_string(::getpid()));
  closecap::fs::remove_all(dir);
  closecap::fs::create_directories(dir / "liberty");
  closecap::fs::create_directories(dir / "kinect/take_01");
  cs::Session s = ExampleSession();
  cs::Recording& r = s.recordings[0];
  r.files.push_back("kinect/take_01/frames.csv");
  r.liberty_bytes = 10;
  r.kinect_frames_written = 3;
  ASSERT_TRUE(closecap::WriteFileAtomic(dir / "liberty/take_01.txt", std::string(10, 'x')).ok());
  std::vector<cs::FrameRow> rows(3);
  for (int i = 0; i < 3; ++i) rows[i] = {i, i, i, "color/a.png", "depth/a.png"};
  ASSERT_TRUE(cs::WriteFramesCsv(dir / "kinect/take_01/frames.csv", rows).ok());
  std::vector<std::string> w;
  EXPECT_TRUE(cs::CheckRecordingFiles(dir, r, cs::kCheckLiberty | cs::kCheckKinect, &w).ok());
  EXPECT_TRUE(w.empty());
  // Cut files of a complete recording are data loss, naming both numbers.
  ASSERT_TRUE(closecap::WriteFileAtomic(dir / "liberty/take_01.txt", std::string(4, 'x')).ok());
  rows.pop_back();
  ASSERT_TRUE(cs::WriteFramesCsv(dir / "kinect/take_01/frames.csv", rows).ok());
  closecap::Status st = cs::CheckRecordingFiles(dir, r, cs::kCheckLiberty, &w);
  EXPECT_NE(st.message().find("take_01.txt has 4 bytes but"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("liberty_bytes: 10 for the complete recording 'take_01' (40.0 %)"), std::string::npos)
      << st.message();
  st = cs::CheckRecordingFiles(dir, r, cs::kCheckKinect, &w);
  EXPECT_NE(st.message().find("frames.csv lists 2 frames but"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("kinect_frames_written: 3"), std::string::npos) << st.message();
  // An incomplete recording is used, with one warning.
  r.complete = false;
  EXPECT_TRUE(cs::CheckRecordingFiles(dir, r, cs::kCheckKinect, &w).ok());
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("recording 'take_01' is incomplete (complete: false in"), std::string::npos) << w[0];
  closecap::fs::remove_all(dir);
}

TEST(OpenSession, ChecksListedFiles) {
  closecap::fs::path dir = closecap::fs::temp_directory_path() / ("cc_open_session_" + std::to_string(::getpid()));
  closecap::fs::remove_all(dir);
  closecap::fs::create_directories(dir / "liberty");
  cs::Session s = ExampleSession();
  ASSERT_TRUE(cs::WriteSessionYaml(cs::SessionYamlPath(dir), s).ok());
  auto r = cs::OpenSession(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("recording 'take_01': missing file liberty/take_01.txt"), std::string::npos)
      << r.status().message();
  ASSERT_TRUE(closecap::WriteFileAtomic(dir / "liberty/take_01.txt", "").ok());
  ASSERT_TRUE(closecap::WriteFileAtomic(dir / "liberty/take_01.idx", std::string(cs::kIdxHeader)).ok());
  r = cs::OpenSession(dir);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->recordings.size(), 2u);
  closecap::fs::remove_all(dir);
}

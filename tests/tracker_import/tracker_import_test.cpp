// Tracker import against session.yaml: a complete recording whose LIBERTY bytes
// were cut is refused, an incomplete one is used with a run warning
// (docs/session_format.md: "The pipeline may use an incomplete recording; it
// must say that it did").
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "pipeline/fs.h"
#include "pipeline/stage.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::tracker {
namespace {

namespace fs = std::filesystem;

class TrackerImportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("cc_tracker_import_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    // Take t01 of the sample session: session.yaml and its LIBERTY files.
    const fs::path src = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / "s01";
    fs::create_directories(dir_ / "liberty");
    fs::copy_file(src / "session.yaml", dir_ / "session.yaml");
    for (const char* f : {"liberty/t01.txt", "liberty/t01.idx"}) fs::copy_file(src / f, dir_ / f);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  // Runs the tracker_import stage on take t01; returns its status and warnings.
  std::pair<Status, std::vector<std::string>> RunStage() {
    const Stage* stage = StageRegistry::Global().Find("tracker_import");
    EXPECT_NE(stage, nullptr);
    SessionConfig ses;
    ses.id = "s01";
    ses.path = dir_;
    TakeConfig take;
    take.id = take.recording = "t01";
    StageContext ctx;
    ctx.session = &ses;
    ctx.take = &take;
    ctx.options = stage->DefaultOptions();
    ctx.output_dir = dir_ / "out";
    fs::remove_all(ctx.output_dir);
    fs::create_directories(ctx.output_dir);
    StageContext::WarningSink sink;
    ctx.warnings = &sink;
    Status st = stage->Run(ctx);
    return {st, sink.messages};
  }
  void ReplaceInSessionYaml(const std::string& from, const std::string& to) {
    std::string y = *ReadFile(dir_ / "session.yaml");
    size_t at = y.find(from, y.find("- label: t01"));
    ASSERT_NE(at, std::string::npos);
    y.replace(at, from.size(), to);
    ASSERT_TRUE(WriteFileAtomic(dir_ / "session.yaml", y).ok());
  }
  // Replaces the first occurrence of `from` in session.yaml (the devices section comes first).
  void ReplaceFirst(const std::string& from, const std::string& to) {
    std::string y = *ReadFile(dir_ / "session.yaml");
    size_t at = y.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    y.replace(at, from.size(), to);
    ASSERT_TRUE(WriteFileAtomic(dir_ / "session.yaml", y).ok());
  }
  fs::path dir_;
};

// An item list without orientation, or commands that disagree with units/items, is an error naming the
// session and the recording (not samples with an identity orientation or a wrong scale).
TEST_F(TrackerImportTest, LibertyConfigurationWithoutOrientationOrDisagreeingIsAnError) {
  const std::string original = *ReadFile(dir_ / "session.yaml");
  std::vector<TrackerSample> samples;
  ImportReport rep;
  auto expect_error = [&](const std::string& what) {
    Status st = ImportRecording(dir_, "t01", ImportOptions{}, &samples, &rep);
    ASSERT_FALSE(st.ok()) << what;
    EXPECT_NE(st.message().find("session s01, recording 't01'"), std::string::npos) << st.message();
    EXPECT_NE(st.message().find(what), std::string::npos) << st.message();
    auto [stage, warnings] = RunStage();
    EXPECT_FALSE(stage.ok());
    EXPECT_NE(stage.message().find("recording 't01'"), std::string::npos) << stage.message();
  };
  ASSERT_TRUE(ImportRecording(dir_, "t01", ImportOptions{}, &samples, &rep).ok());

  // Recorded without the quaternion: both the O command and items say so.
  ReplaceFirst("\"O*,2,7,8,9,1\"", "\"O*,2,8,9,1\"");
  ReplaceFirst("items: [2, 7, 8, 9, 1]", "items: [2, 8, 9, 1]");
  expect_error("no orientation item");
  ASSERT_TRUE(WriteFileAtomic(dir_ / "session.yaml", original).ok());

  // Commands say inches, units says cm.
  ReplaceFirst("\"U1\"", "\"U0\"");
  expect_error("set units in but units is cm");
  ASSERT_TRUE(WriteFileAtomic(dir_ / "session.yaml", original).ok());

  // Commands say the default Euler list, items the quaternion list.
  ReplaceFirst("\"O*,2,7,8,9,1\"", "\"O*,2,4,8,9,1\"");
  expect_error("set the item list 2,4,8,9,1 but items is [2,7,8,9,1]");
  ASSERT_TRUE(WriteFileAtomic(dir_ / "session.yaml", original).ok());
  ASSERT_TRUE(ImportRecording(dir_, "t01", ImportOptions{}, &samples, &rep).ok());
}

TEST_F(TrackerImportTest, TruncatedCompleteRecordingFailsIncompleteOneWarns) {
  auto [ok, none] = RunStage();
  ASSERT_TRUE(ok.ok()) << ok.message();
  EXPECT_TRUE(none.empty());
  std::vector<TrackerSample> samples;
  ImportReport rep;
  ASSERT_TRUE(ImportRecording(dir_, "t01", ImportOptions{}, &samples, &rep).ok());
  const uint64_t all_frames = rep.frames;

  // Cut to 40 % of the liberty_bytes session.yaml records (1326024).
  const std::string full = *ReadFile(dir_ / "liberty/t01.txt");
  ASSERT_EQ(full.size(), 1326024u);
  ASSERT_TRUE(WriteFileAtomic(dir_ / "liberty/t01.txt", full.substr(0, full.size() * 2 / 5)).ok());
  Status cut = ImportRecording(dir_, "t01", ImportOptions{}, &samples, &rep);
  ASSERT_FALSE(cut.ok());
  EXPECT_EQ(cut.code(), StatusCode::kDataLoss);
  EXPECT_NE(cut.message().find("t01.txt has 530409 bytes but"), std::string::npos) << cut.message();
  EXPECT_NE(cut.message().find("records liberty_bytes: 1326024 for the complete recording 't01' (40.0 %)"),
            std::string::npos) << cut.message();
  EXPECT_FALSE(RunStage().first.ok());

  // The same bytes in a recording the recorder never closed: used, with a warning.
  ReplaceInSessionYaml("complete: true", "complete: false");
  auto [used, warnings] = RunStage();
  ASSERT_TRUE(used.ok()) << used.message();
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("recording 't01' is incomplete (complete: false in"), std::string::npos) << warnings[0];
  ASSERT_TRUE(ImportRecording(dir_, "t01", ImportOptions{}, &samples, &rep).ok());
  EXPECT_LT(rep.frames, all_frames / 2);
  RecordProperty("frames_used_of", std::to_string(rep.frames) + " of " + std::to_string(all_frames));
  EXPECT_FALSE(rep.recording_complete);
}

}  // namespace
}  // namespace closecap::tracker

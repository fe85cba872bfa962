// End to end: `closecap publish` on the fake database (fake_database.h, whose
// takes play the animated RiggedFigure glb), then the release in a real browser:
// tools/clients/site_check.js drives Debian's Chromium through Playwright over
// file:// and over a local HTTP server (index lists every take, filters, each
// take page loads its glb without console errors, the canvas changes between
// t = 0 and t = 1 s, the scrubber moves the animation, no link is broken).
// CLOSECAP_PUBLISH_RELEASE=DIR checks an existing release instead (e.g. the sample database's).
// The release is published with --previews, so site_check also checks the index's thumbnails and the take
// pages' preview videos; PublishPreviews checks the rendered files themselves (PNG size, the mp4's
// duration by ffprobe, SHA256SUMS) and re-publishing with and without previews.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <set>

#include "pipeline/fs.h"
#include "tests/common/child_process.h"
#include "tests/publish/fake_database.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;
using testing::Child;
using testing::FakeDatabase;
using testing::Spawn;
using testing::WaitFor;

const fs::path kSrc = CLOSECAP_SOURCE_DIR;

TEST(PublishSite, ReleasePlaysInChromium) {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/node"})
    ASSERT_TRUE(fs::exists(p)) << p << " missing: run scripts/install_deps.sh";
  ASSERT_TRUE(fs::exists(kSrc / "tools/clients/node_modules/playwright-core")) << "run scripts/install_deps.sh";
  const fs::path work = fs::temp_directory_path() / ("cc_publish_site_" + std::to_string(::getpid()));
  fs::remove_all(work);
  fs::create_directories(work);
  fs::path release;
  if (const char* env = std::getenv("CLOSECAP_PUBLISH_RELEASE"); env && *env) {
    release = env;
  } else {
    FakeDatabase db(work / "db");
    db.Build();
    release = work / "release";
    Child c = Spawn({std::string(CLOSECAP_BIN_DIR) + "/closecap", "publish", db.config().string(), "--to",
                     release.string(), "--previews"},
                    work / "publish");
    ASSERT_TRUE(WaitFor(&c, 300));
    ASSERT_EQ(c.ExitCode(), 0) << c.Stdout() << c.Stderr();
  }
  Child b = Spawn({"/usr/bin/node", (kSrc / "tools/clients/site_check.js").string(), release.string(), "--http",
                   "--json", (work / "site_check.json").string()},
                  work / "site_check");
  ASSERT_TRUE(WaitFor(&b, 900)) << "site_check hung";
  std::cout << b.Stdout();
  EXPECT_EQ(b.ExitCode(), 0) << b.Stdout() << b.Stderr();
  EXPECT_NE(b.Stdout().find(" passed, 0 failed"), std::string::npos);
  if (!HasFailure()) fs::remove_all(work);
}

// The output of a shell command (stdout).
std::string Shell(const std::string& cmd) {
  std::string out;
  if (FILE* p = ::popen(cmd.c_str(), "r")) {
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    ::pclose(p);
  }
  return out;
}

// Width and height of a PNG (its IHDR), or {0, 0}.
std::pair<int, int> PngSize(const std::string& b) {
  if (b.size() < 24 || b.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0 || b.compare(12, 4, "IHDR") != 0) return {0, 0};
  auto be32 = [&](size_t o) {
    return int((uint8_t(b[o]) << 24) | (uint8_t(b[o + 1]) << 16) | (uint8_t(b[o + 2]) << 8) | uint8_t(b[o + 3]));
  };
  return {be32(16), be32(20)};
}

Child PublishRelease(const FakeDatabase& db, const fs::path& release, const std::string& previews, const fs::path& log) {
  Child c = Spawn({std::string(CLOSECAP_BIN_DIR) + "/closecap", "publish", db.config().string(), "--to",
                   release.string(), previews, "--list"},
                  log);
  EXPECT_TRUE(WaitFor(&c, 600)) << "publish hung";
  return c;
}

TEST(PublishPreviews, ThumbnailAndVideoPerTakeCoveredBySha256sums) {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/node", "/usr/bin/ffmpeg", "/usr/bin/ffprobe"})
    ASSERT_TRUE(fs::exists(p)) << p << " missing: run scripts/install_deps.sh";
  const fs::path work = fs::temp_directory_path() / ("cc_publish_previews_" + std::to_string(::getpid()));
  fs::remove_all(work);
  fs::create_directories(work);
  FakeDatabase db(work / "db");
  db.Build();
  const fs::path release = work / "release";
  Child c = PublishRelease(db, release, "--previews", work / "publish1");
  ASSERT_EQ(c.ExitCode(), 0) << c.Stdout() << c.Stderr();
  std::cout << c.Stderr();

  auto catalogue = ReadFile(release / "database.json");
  ASSERT_TRUE(catalogue.ok());
  const nlohmann::json cat = nlohmann::json::parse(*catalogue);
  auto sums = ReadFile(release / "SHA256SUMS");
  ASSERT_TRUE(sums.ok());
  int takes = 0;
  for (const auto& s : cat["sessions"]) {
    for (const auto& t : s["takes"]) {
      ++takes;
      const std::string id = t["session"].get<std::string>() + "/" + t["take"].get<std::string>();
      SCOPED_TRACE(id);
      const fs::path dir = release / "takes" / t["session"].get<std::string>() / t["take"].get<std::string>();
      const nlohmann::json take = nlohmann::json::parse(*ReadFile(dir / "take.json"));
      ASSERT_TRUE(take.contains("previews"));
      const auto& pv = take["previews"];
      const int w = pv["width"], h = pv["height"], fps = pv["fps"];
      EXPECT_EQ(t["thumbnail"], "takes/" + id + "/thumbnail.png");
      EXPECT_EQ(t["preview"], "takes/" + id + "/preview.mp4");
      // The thumbnail: a non-empty PNG of the configured size.
      auto png = ReadFile(dir / "thumbnail.png");
      ASSERT_TRUE(png.ok());
      EXPECT_GT(png->size(), 1000u);
      EXPECT_EQ(PngSize(*png), std::make_pair(w, h));
      // The video: H.264 yuv420p at that size, as long as the take within one frame of the video rate.
      const std::string mp4 = (dir / "preview.mp4").string();
      EXPECT_GT(fs::file_size(mp4), 1000u);
      const std::string stream =
          Shell("/usr/bin/ffprobe -v error -select_streams v:0 -show_entries stream=codec_name,pix_fmt,width,height "
              "-of csv=p=0 '" + mp4 + "'");
      EXPECT_EQ(stream, "h264," + std::to_string(w) + "," + std::to_string(h) + ",yuv420p\n");
      const std::string dur = Shell("/usr/bin/ffprobe -v error -show_entries format=duration -of csv=p=0 '" + mp4 + "'");
      ASSERT_FALSE(dur.empty());
      const double want = take["duration_s"];
      EXPECT_NEAR(std::stod(dur), want, 1.0 / fps + 1e-6) << "ffprobe duration " << dur;
      // Both are listed in SHA256SUMS, and the pages show them.
      for (const char* f : {"thumbnail.png", "preview.mp4"})
        EXPECT_NE(sums->find("  takes/" + id + "/" + f + "\n"), std::string::npos) << f << " not in SHA256SUMS";
      const std::string page = *ReadFile(dir / "take.html");
      EXPECT_NE(page.find("<video id=\"preview\" src=\"preview.mp4\" poster=\"thumbnail.png\""), std::string::npos);
      EXPECT_NE(page.find(" muted loop "), std::string::npos);
      EXPECT_NE(ReadFile(release / "index.html")->find("<img src=\"takes/" + id + "/thumbnail.png\""), std::string::npos);
    }
  }
  EXPECT_EQ(takes, 3);
  EXPECT_EQ(std::system(("cd '" + release.string() + "' && sha256sum -c --strict --quiet SHA256SUMS").c_str()), 0);

  // Nothing changed: nothing is rendered or written again.
  Child again = PublishRelease(db, release, "--previews", work / "publish2");
  ASSERT_EQ(again.ExitCode(), 0) << again.Stderr();
  EXPECT_NE(again.Stdout().find("files written 0,"), std::string::npos) << again.Stdout();
  EXPECT_EQ(again.Stderr().find("render_previews:"), std::string::npos) << again.Stderr();

  // One take re-processed: only its previews are rendered again.
  db.Build(1);
  Child one = PublishRelease(db, release, "--previews", work / "publish3");
  ASSERT_EQ(one.ExitCode(), 0) << one.Stderr();
  EXPECT_NE(one.Stderr().find("render_previews: 1 takes"), std::string::npos) << one.Stderr();
  EXPECT_NE(one.Stdout().find("written takes/s01/t01/preview.mp4"), std::string::npos) << one.Stdout();
  EXPECT_EQ(one.Stdout().find("written takes/s01/t02/"), std::string::npos) << one.Stdout();
  EXPECT_EQ(std::system(("cd '" + release.string() + "' && sha256sum -c --strict --quiet SHA256SUMS").c_str()), 0);

  // --no-previews: the files go, and no page names them.
  Child off = PublishRelease(db, release, "--no-previews", work / "publish4");
  ASSERT_EQ(off.ExitCode(), 0) << off.Stderr();
  EXPECT_NE(off.Stdout().find("removed 6"), std::string::npos) << off.Stdout();
  EXPECT_FALSE(fs::exists(release / "takes/s01/t01/preview.mp4"));
  EXPECT_EQ(ReadFile(release / "index.html")->find("thumbnail.png"), std::string::npos);
  EXPECT_EQ(ReadFile(release / "takes/s01/t01/take.html")->find("preview.mp4"), std::string::npos);
  EXPECT_EQ(std::system(("cd '" + release.string() + "' && sha256sum -c --strict --quiet SHA256SUMS").c_str()), 0);
  if (!HasFailure()) fs::remove_all(work);
}

}  // namespace
}  // namespace closecap

// End to end: `closecap publish` on the fake database (fake_database.h, whose
// takes play the animated RiggedFigure glb), then the release in a real browser:
// tools/clients/site_check.js drives Debian's Chromium through Playwright over
// file:// and over a local HTTP server (index lists every take, filters, each
// take page loads its glb without console errors, the canvas changes between
// t = 0 and t = 1 s, the scrubber moves the animation, no link is broken).
// CLOSECAP_PUBLISH_RELEASE=DIR checks an existing release instead (e.g. the sample database's).
#include <gtest/gtest.h>

#include <cstdlib>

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
                     release.string()},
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

}  // namespace
}  // namespace closecap

# Publish (issue 14): the release on a small fake database (fake_database.h): layout, sha256sum -c,
# determinism, re-publishing one changed take (integration); the site in Chromium via Playwright (e2e).
closecap_add_gtest(publish_test
  SOURCES publish_test.cpp
  LIBS closecap_publish
  LABEL integration)
add_dependencies(publish_test closecap)

closecap_add_gtest(publish_site_test
  SOURCES publish_site_test.cpp
  LIBS closecap_core
  LABEL e2e)
add_dependencies(publish_site_test closecap)

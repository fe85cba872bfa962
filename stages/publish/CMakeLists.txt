# Publish (issue 14): the public release of a processed database (downloads, catalogue, SHA256SUMS, a static
# site with a three.js take viewer). closecap_publish is the testable library; the plugin adds `closecap publish`.
# The site's templates live in tools/site/, three.js in tools/clients/node_modules/three (npm, install_deps.sh);
# previews (thumbnails, preview videos) are rendered by tools/clients/render_previews.js (Chromium, ffmpeg).
add_library(closecap_publish STATIC publish.cpp site.cpp js_bundle.cpp previews.cpp reproduce_release.cpp)
target_link_libraries(closecap_publish PUBLIC closecap_core closecap_export)

closecap_add_plugin(closecap_publish_command SOURCES publish_command.cpp reproduce_release_command.cpp LIBS closecap_publish)
target_compile_definitions(closecap_publish_command PRIVATE
  CLOSECAP_SITE_DIR="${CMAKE_SOURCE_DIR}/tools/site"
  CLOSECAP_THREE_DIR="${CMAKE_SOURCE_DIR}/tools/clients/node_modules/three"
  CLOSECAP_CLIENTS_DIR="${CMAKE_SOURCE_DIR}/tools/clients")

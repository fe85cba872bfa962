#include "pipeline/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

#include <cstdlib>
#include <mutex>

namespace closecap {

void InitLogging() {
  static std::once_flag once;
  std::call_once(once, [] {
    auto logger = spdlog::stderr_color_mt("closecap");
    logger->set_pattern("%^%l%$ %v");
    spdlog::set_default_logger(logger);
    const char* level = std::getenv("CLOSECAP_LOG_LEVEL");
    spdlog::set_level(level ? spdlog::level::from_str(level) : spdlog::level::info);
  });
}

}  // namespace closecap

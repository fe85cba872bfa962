// Logging: spdlog, one process-wide logger on stderr.
#pragma once

#include <spdlog/spdlog.h>

namespace closecap {
// Sets up the stderr logger once ("info" unless CLOSECAP_LOG_LEVEL says otherwise).
void InitLogging();
}  // namespace closecap

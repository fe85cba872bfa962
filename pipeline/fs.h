// File-system helpers. Every output closecap writes goes through these: data is
// written to a temporary name in the destination folder, flushed, then renamed,
// so a killed process never leaves a half-written file under the final name.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "pipeline/status.h"

namespace closecap {

namespace fs = std::filesystem;

Result<std::string> ReadFile(const fs::path& path);

// Writes `data` to `path` atomically (temp file in the same folder, fsync, rename).
// A full disk or any write error gives an IoError naming the file and leaves the
// previous content of `path`, if any, untouched.
Status WriteFileAtomic(const fs::path& path, std::string_view data);

// Creates (or atomically replaces) a symbolic link `link` -> `target`.
Status ReplaceSymlink(const fs::path& target, const fs::path& link);

// fsync a directory so that renames inside it are durable.
void FsyncDir(const fs::path& dir);

// A unique temporary name next to `path` (same folder, same file system).
fs::path TempSiblingPath(const fs::path& path);

}  // namespace closecap

#pragma once
// Crash-safe output: content goes to a temporary file beside the target, which is renamed over
// the target only after a complete, flushed write. A failed write leaves the old target intact.
#include <filesystem>
#include <functional>
#include <ostream>
#include <string>

namespace pvdb {

// Calls write(stream) on a temporary file, then renames it to `target`. Throws InputError
// naming `target` when the directory is not writable or the write fails (disk full, ...).
void write_atomically(const std::filesystem::path& target,
                      const std::function<void(std::ostream&)>& write);

// Writes a whole string atomically.
void write_text_atomically(const std::filesystem::path& target, const std::string& text);

}  // namespace pvdb

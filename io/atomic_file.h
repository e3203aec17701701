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

// How replace_directory swapped: one renameat2(RENAME_EXCHANGE), or, where the filesystem
// refuses it (NFS, some FUSE) or PVDB_NO_RENAME_EXCHANGE is set, two renames via a copy aside.
enum class DirectorySwap { kExchange, kRenameAside };

// Puts the complete directory `fresh` in the place of `dir` (which may be missing), then removes
// the old one. A kill at any instant leaves `dir` old or new, or, between the fallback's two
// renames, the old one aside, which recover_replaced_directory(dir) moves back. Throws InputError.
DirectorySwap replace_directory(const std::filesystem::path& fresh,
                                const std::filesystem::path& dir);

// Finishes or undoes a replace_directory cut short: with `dir` missing, the old directory set
// aside returns to `dir` (true); with `dir` present, a leftover aside copy is removed.
bool recover_replaced_directory(const std::filesystem::path& dir);

}  // namespace pvdb

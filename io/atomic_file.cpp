#include "io/atomic_file.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "io/error.h"

namespace pvdb {
namespace fs = std::filesystem;

namespace {
fs::path temporary_beside(const fs::path& target) {
  return target.parent_path() /
         ("." + target.filename().string() + ".tmp" + std::to_string(::getpid()));
}

// Calls write(temporary path), then renames the temporary over `target`.
void write_atomically_via_path(const fs::path& target,
                               const std::function<void(const fs::path&)>& write) {
  const fs::path tmp = temporary_beside(target);
  try {
    write(tmp);
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw InputError(target.string(), "cannot move the finished file into place: " + ec.message());
  }
}

}  // namespace

void write_atomically(const fs::path& target, const std::function<void(std::ostream&)>& write) {
  write_atomically_via_path(target, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(target.string(), "cannot open for writing");
    write(out);
    out.flush();
    if (!out) throw InputError(target.string(), "write failed (disk full?)");
    out.close();
    if (!out) throw InputError(target.string(), "write failed on close (disk full?)");
  });
}

void write_text_atomically(const fs::path& target, const std::string& text) {
  write_atomically(target, [&](std::ostream& out) { out << text; });
}

}  // namespace pvdb

#include "io/atomic_file.h"

#include <fcntl.h>
#include <stdio.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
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

// Where replace_directory's fallback keeps the old directory between its two renames.
fs::path aside_of(const fs::path& dir) {
  return dir.parent_path() / ("." + dir.filename().string() + ".old");
}

void rename_or_throw(const fs::path& from, const fs::path& to, const fs::path& named) {
  std::error_code ec;
  fs::rename(from, to, ec);
  if (ec) throw InputError(named.string(), "cannot move the directory into place: " + ec.message());
}

bool exchange_refused(int error) {
  return error == EINVAL || error == ENOSYS || error == EOPNOTSUPP;
}
}  // namespace

DirectorySwap replace_directory(const fs::path& fresh, const fs::path& dir) {
  recover_replaced_directory(dir);
  std::error_code ec;
  if (!fs::exists(dir, ec)) {
    rename_or_throw(fresh, dir, dir);
    return DirectorySwap::kExchange;
  }
  const char* forced = std::getenv("PVDB_NO_RENAME_EXCHANGE");
  if (!(forced && *forced && std::strcmp(forced, "0") != 0)) {
    if (::renameat2(AT_FDCWD, fresh.c_str(), AT_FDCWD, dir.c_str(), RENAME_EXCHANGE) == 0) {
      fs::remove_all(fresh, ec);  // now the old directory
      return DirectorySwap::kExchange;
    }
    if (!exchange_refused(errno))
      throw InputError(dir.string(), std::string("cannot replace the directory atomically: ") +
                                         std::strerror(errno));
  }
  // Each rename is atomic on every POSIX filesystem, NFS included; between the two, the old
  // directory waits aside for recover_replaced_directory.
  const fs::path aside = aside_of(dir);
  rename_or_throw(dir, aside, dir);
  rename_or_throw(fresh, dir, dir);
  fs::remove_all(aside, ec);
  return DirectorySwap::kRenameAside;
}

bool recover_replaced_directory(const fs::path& dir) {
  const fs::path aside = aside_of(dir);
  std::error_code ec;
  if (!fs::exists(aside, ec)) return false;
  if (fs::exists(dir, ec)) {
    fs::remove_all(aside, ec);  // the new directory is in place; the old one was being removed
    return false;
  }
  rename_or_throw(aside, dir, dir);
  return true;
}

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

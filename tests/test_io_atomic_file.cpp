// replace_directory / recover_replaced_directory: after each step a kill can interrupt, the
// directory holds the old or the new content (or the old one waits aside and recovery puts it
// back), with RENAME_EXCHANGE and with the two-rename fallback.
#include <stdlib.h>

#include <catch2/catch.hpp>

#include "fixtures.h"
#include "io/atomic_file.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {
void make_dir(const fs::path& dir, const std::string& content) {
  fs::remove_all(dir);
  write_text(dir / "state.txt", content);
}
std::string content_of(const fs::path& dir) { return read_text(dir / "state.txt"); }
}  // namespace

TEST_CASE("replace_directory swaps a whole directory, by exchange or by two renames", "[io]") {
  const fs::path root = fresh_dir("atomic_dir");
  const fs::path dir = root / "checkpoint", fresh = root / ".checkpoint.tmp",
                 aside = root / ".checkpoint.old";
  make_dir(fresh, "first");
  CHECK(replace_directory(fresh, dir) == DirectorySwap::kExchange);  // nothing to replace
  CHECK(content_of(dir) == "first");
  CHECK_FALSE(fs::exists(fresh));

  make_dir(fresh, "second");
  CHECK(replace_directory(fresh, dir) == DirectorySwap::kExchange);
  CHECK(content_of(dir) == "second");
  CHECK_FALSE(fs::exists(fresh));

  ::setenv("PVDB_NO_RENAME_EXCHANGE", "1", 1);
  make_dir(fresh, "third");
  const DirectorySwap swap = replace_directory(fresh, dir);
  ::unsetenv("PVDB_NO_RENAME_EXCHANGE");
  CHECK(swap == DirectorySwap::kRenameAside);
  CHECK(content_of(dir) == "third");
  CHECK_FALSE(fs::exists(fresh));
  CHECK_FALSE(fs::exists(aside));
}

TEST_CASE("recover_replaced_directory undoes or finishes a swap a kill cut short", "[io]") {
  const fs::path root = fresh_dir("atomic_dir_recover");
  const fs::path dir = root / "checkpoint", aside = root / ".checkpoint.old";
  CHECK_FALSE(recover_replaced_directory(dir));  // nothing at all
  CHECK_FALSE(fs::exists(dir));

  make_dir(aside, "old");  // killed between the renames: the old one waits aside
  CHECK(recover_replaced_directory(dir));
  CHECK(content_of(dir) == "old");
  CHECK_FALSE(fs::exists(aside));

  make_dir(aside, "old");  // killed after the second rename: the new one stands
  make_dir(dir, "new");
  CHECK_FALSE(recover_replaced_directory(dir));
  CHECK(content_of(dir) == "new");
  CHECK_FALSE(fs::exists(aside));

  make_dir(aside, "old");  // the next swap recovers first, then replaces
  fs::remove_all(dir);
  make_dir(root / ".checkpoint.tmp", "newer");
  replace_directory(root / ".checkpoint.tmp", dir);
  CHECK(content_of(dir) == "newer");
  CHECK_FALSE(fs::exists(aside));
}

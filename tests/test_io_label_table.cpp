// ScanNet label tables: v1/v2 detection by header, lookups by raw id and by name, errors.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "io/error.h"
#include "io/label_table.h"

namespace fs = std::filesystem;

namespace {
fs::path temp_file(const std::string& name, const std::string& content) {
  const fs::path dir = fs::temp_directory_path() / "pvdb_test_io_label_table";
  fs::create_directories(dir);
  const fs::path path = dir / name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}
}  // namespace

TEST_CASE("v1 table: category names, CRLF lines, empty nyu40id", "[io][labels]") {
  const pvdb::LabelTable t =
      pvdb::read_label_table(temp_file("v1.tsv",
                                       "id\tcategory\tcount\tnyuId\tnyu40id\teigen13id\r\n"
                                       "1\twall\t7274\t21\t1\t12\r\n"
                                       "2\tchair\t5419\t5\t5\t4\r\n"
                                       "203\tstorage\t8\t\t\t\r\n"
                                       "40\tkitchen cabinets\t10\t3\t3\t6\r\n"));
  CHECK(t.version() == pvdb::LabelTableVersion::kV1);
  CHECK(t.size() == 4);
  CHECK(t.nyu40_of_id(2) == 5);
  CHECK(t.nyu40_of_id(40) == 3);
  CHECK(t.nyu40_of_id(203) == 0);  // no nyu40 id
  CHECK(t.nyu40_of_id(999) == 0);  // absent
  CHECK(t.nyu40_of_name("kitchen cabinets") == 3);
  CHECK(t.nyu40_of_name("wall") == 1);
  CHECK(t.nyu40_of_name("Wall") == 0);  // exact match only
}

TEST_CASE("v2 table: names are raw_category, not category", "[io][labels]") {
  const pvdb::LabelTable t =
      pvdb::read_label_table(temp_file("v2.tsv",
                                       "id\traw_category\tcategory\tcount\tnyu40id\n"
                                       "3\tkitchen cabinet\tcabinet\t10\t3\n"
                                       "7\tstool\tstool\t3\t40\n"
                                       "9\toffice chair\tchair\t2\t5\n"));
  CHECK(t.version() == pvdb::LabelTableVersion::kV2);
  CHECK(t.nyu40_of_name("office chair") == 5);
  CHECK(t.nyu40_of_name("chair") == 0);
  CHECK(t.nyu40_of_id(7) == 40);
}

TEST_CASE("a repeated id takes its last row", "[io][labels]") {
  const pvdb::LabelTable t = pvdb::read_label_table(temp_file(
      "dup.tsv",
      "id\traw_category\tcategory\tnyu40id\n107\tpipe\tpipe\t40\n107\tpipes\tpipe\t38\n"));
  CHECK(t.size() == 1);
  CHECK(t.nyu40_of_id(107) == 38);
  CHECK(t.nyu40_of_name("pipe") == 40);
  CHECK(t.nyu40_of_name("pipes") == 38);
}

TEST_CASE("malformed label tables are rejected with the file and line", "[io][labels]") {
  const auto error_of = [](const fs::path& p) -> std::string {
    try {
      pvdb::read_label_table(p);
    } catch (const pvdb::InputError& e) {
      return e.what();
    }
    return "";
  };
  const fs::path header = temp_file("header.tsv", "id\tname\tnyu40\n1\twall\t1\n");
  CHECK_THAT(error_of(header), Catch::Contains(header.string()) && Catch::Contains("header"));
  CHECK_THAT(error_of(temp_file("id.tsv", "id\tcategory\tnyu40id\nx1\twall\t1\n")),
             Catch::Contains("line 2") && Catch::Contains("id 'x1' is not an integer"));
  CHECK_THAT(error_of(temp_file("nyu.tsv", "id\tcategory\tnyu40id\n1\twall\tone\n")),
             Catch::Contains("nyu40id 'one'"));
  CHECK_THAT(error_of(temp_file("empty.tsv", "")), Catch::Contains("empty"));
  CHECK_THAT(error_of(fs::temp_directory_path() / "pvdb_no_table.tsv"),
             Catch::Contains("cannot open"));
}

TEST_CASE("the real ScanNet v1 and v2 tables", "[io][labels][data]") {
  const fs::path dir = fs::path(PVDB_SHARED_DATA) / "scannet-scene0000_00-gt";
  if (!fs::exists(dir)) {
    WARN("skipped: " << dir << " is absent");
    return;
  }
  const pvdb::LabelTable v1 = pvdb::read_label_table(dir / "scannet-labels.v1.combined.tsv");
  CHECK(v1.version() == pvdb::LabelTableVersion::kV1);
  CHECK(v1.size() == 1163);
  CHECK(v1.nyu40_of_name("wall") == 1);
  CHECK(v1.nyu40_of_name("chair") == 5);
  CHECK(v1.nyu40_of_name("couch") == 6);  // sofa
  CHECK(v1.nyu40_of_id(2) == 5);
  const pvdb::LabelTable v2 = pvdb::read_label_table(dir / "scannetv2-labels.combined.tsv");
  CHECK(v2.version() == pvdb::LabelTableVersion::kV2);
  CHECK(v2.size() == 549);           // 607 rows, ids repeat
  CHECK(v2.nyu40_of_id(107) == 38);  // last of 'pipe' (40) and 'pipes' (38)
  CHECK(v2.nyu40_of_id(1) == 1);
  CHECK(v2.nyu40_of_name("chair") == 5);
  CHECK(v2.nyu40_of_name("furnace") == 39);  // the row with trailing empty columns cut short
}

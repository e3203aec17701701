// `simulate --mesh-gt`: a sequence rendered from a labelled ScanNet-format GT mesh. The GT here is
// the project's own (a simulated room's ScanNet files), so the test needs no outside data.
#include <catch2/catch.hpp>

#include <map>
#include <set>

#include <nlohmann/json.hpp>

#include "fixtures.h"
#include "io/label_table.h"
#include "io/scannet_gt.h"
#include "io/sequence.h"

using namespace pvdb;
using namespace pvdb::testing;

TEST_CASE("simulate --mesh-gt renders a sequence whose labels match the source GT", "[cli][simulate]") {
  const fs::path room = fresh_dir("meshgt_room"), seq = fresh_dir("meshgt_seq");
  const std::string cli = PVDB_CLI;
  CommandResult r = run_command(cli + " simulate --out '" + room.string() +
                                    "' --seed 3 --frames 12 --width 160 --height 120 --name room3",
                                room / "log");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  r = run_command(cli + " simulate --out '" + seq.string() + "' --mesh-gt '" + room.string() +
                      "' --scene room3 --label-map '" + (room / "labels.combined.tsv").string() +
                      "' --frames 8 --width 160 --height 120 --name again",
                  seq / "log");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  // The new sequence reads through the ScanNet readers, with depth everywhere it sees the room.
  Sequence s = Sequence::open(seq);
  REQUIRE(s.size() == 8);
  const FrameData f = s.load(0, true);
  CHECK(cv::countNonZero(f.depth) > 160 * 120 / 2);
  // Its GT holds the source's objects with their classes (a subset: only what was seen).
  const LabelTable table = read_label_table(room / "labels.combined.tsv");
  const ScanNetScene source = read_scannet_gt(room, "room3", table);
  const ScanNetScene again = read_scannet_gt(seq, "again", read_label_table(seq / "labels.combined.tsv"));
  std::map<int, int> source_class, again_class;
  for (std::size_t i = 0; i < source.mesh.vertices.size(); ++i)
    if (source.mesh.instances[i] > 0) source_class[source.mesh.instances[i]] = source.mesh.labels[i];
  for (std::size_t i = 0; i < again.mesh.vertices.size(); ++i)
    if (again.mesh.instances[i] > 0) again_class[again.mesh.instances[i]] = again.mesh.labels[i];
  REQUIRE(again_class.size() >= 3);
  // Stuff ids are renumbered after the things, so compare the multiset of classes seen.
  std::multiset<int> classes_source, classes_again;
  for (auto [id, c] : again_class) classes_again.insert(c);
  for (auto [id, c] : source_class) classes_source.insert(c);
  for (int c : classes_again) CHECK(classes_source.count(c) >= classes_again.count(c));
}

// The .vdb check OpenVDB's reader runs behind (grids/vdb_guard.h): maps written by save_map and
// grids as OpenVDB's own writers store them pass it and load; each field set wrong at its place
// gives its own error at its byte; and the regression inputs tests/data/bad/map_*.vdb, each of
// which broke OpenVDB 10's reader (gigabytes allocated, nodes leaked, a heap buffer overflow or
// an invalid bool, as the old fuzz_map saw them), give one clear InputError from load_map.
#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>

#include <catch2/catch.hpp>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "grids/map_file.h"
#include "grids/vdb_guard.h"
#include "tests/fixtures.h"
#include "tests/input_error.h"

namespace fs = std::filesystem;
using pvdb::testing::error_of;

namespace {
const fs::path kBad = fs::path(PVDB_SOURCE_DIR) / "tests" / "data" / "bad";

// Bytes of the header (magic, format version, library version, offsets flag, UUID).
constexpr std::size_t kHeaderBytes = 8 + 4 + 8 + 1 + 36;

// A map whose grids hold one leaf at the origin with three observed voxels.
pvdb::MapFile small_map(bool color) {
  pvdb::MapFile map;
  map.grids = pvdb::MapGrids::create(pvdb::MapSettings{0.05, 0.15, color});
  const auto leaves = map.grids.touch_leaves({openvdb::Coord(0, 0, 0)});
  for (int i = 0; i < 3; ++i) {
    leaves[0].tsdf->setValueOn(i, 0.01f * i);
    leaves[0].weight->setValueOn(i, 1.0f);
    leaves[0].instance->setValueOn(i, 1);
    leaves[0].instance_weight->setValueOn(i, 1.0f);
    if (color) leaves[0].color->setValueOn(i, openvdb::Vec3s(0.5f, 0.25f, 1.0f));
  }
  return map;
}

std::string saved_map_bytes() {
  const fs::path path = pvdb::testing::fresh_dir("guard_saved") / "map.vdb";
  pvdb::save_map(path, small_map(false));
  return pvdb::testing::read_text(path);
}

// The check's problem for a file of these bytes (the text after "PATH: not a readable .vdb
// file: "); fails the test when it passes the file or says something else first.
std::string problem_of(const std::string& bytes) {
  const fs::path path = pvdb::testing::scratch_root() / "guard_case.vdb";
  pvdb::testing::write_text(path, bytes);
  const std::string message = error_of([&] { pvdb::check_vdb_file(path); });
  const std::string prefix = path.string() + ": not a readable .vdb file: ";
  REQUIRE(message.compare(0, prefix.size(), prefix) == 0);
  return message.substr(prefix.size());
}

std::string at_byte(std::size_t at) { return " (byte " + std::to_string(at) + ")"; }

template <typename T>
void put(std::string& bytes, std::size_t at, T value) {
  REQUIRE(at + sizeof(T) <= bytes.size());
  std::memcpy(&bytes[at], &value, sizeof(T));
}

template <typename T>
T got(const std::string& bytes, std::size_t at) {
  T value;
  std::memcpy(&value, &bytes[at], sizeof(T));
  return value;
}

// The offset just past the first occurrence of `landmark`.
std::size_t after(const std::string& bytes, const std::string& landmark) {
  const std::size_t at = bytes.find(landmark);
  REQUIRE(at != std::string::npos);
  return at + landmark.size();
}

// Places in the first grid's tree, for a file whose first grid holds one leaf in one upper and
// one lower node (RootNode, InternalNode and LeafNode::readTopology / readBuffers).
struct FirstTree {
  std::size_t topology;     // buffer count, background, root tile count, root child count
  std::size_t upper;        // child origin, then child mask, value mask, flag, chunk
  std::size_t upper_flag;   // value array flag
  std::size_t lower;        // child mask
  std::size_t leaf_buffer;  // the leaf's buffer: its value mask, flag, chunk
  explicit FirstTree(const std::string& bytes) {
    topology = after(bytes, "UniformScaleMap") + 5 * 3 * sizeof(double);
    upper = topology + 4 + 4 + 4 + 4;
    upper_flag = upper + 12 + 2 * 4096;
    lower = upper_flag + 1 + 8 + chunk_bytes(bytes, upper_flag + 1);
    const std::size_t lower_chunk = lower + 2 * 512 + 1;
    leaf_buffer = lower_chunk + 8 + chunk_bytes(bytes, lower_chunk) + 64;
  }
  static std::size_t chunk_bytes(const std::string& bytes, std::size_t at) {
    const auto stored = got<std::int64_t>(bytes, at);
    return static_cast<std::size_t>(stored < 0 ? -stored : stored);
  }
};

struct Case {
  std::string file;
  std::string message;  // expected after "PATH: "
};

// Every tests/data/bad/map_* file must appear here (checked below); tests/test_io_bad_inputs.cpp
// lists the others. Made from small valid files by setting one field each.
const std::vector<Case> kMapCases = {
    {"map_huge_string_length.vdb",  // readString: a 4 GB std::string
     "not a readable .vdb file: file metadata name of 4294967295 bytes exceeds the 56 bytes "
     "left (byte 61)"},
    {"map_huge_metadata_size.vdb",  // StringMetadata: a 4 GB std::string
     "not a readable .vdb file: file metadata 'writer' value of 4294967280 bytes exceeds the 60 "
     "bytes left (byte 152)"},
    {"map_delayed_load_count.vdb",  // DelayedLoadMetadata: 2^32 masks and 2^32 chunk sizes
     "not a readable .vdb file: grid 'tsdf' metadata 'file_delayed_load' counts 4294967295 "
     "leaves, more than a file of 9851 bytes holds (byte 206)"},
    {"map_root_tile_count.vdb",  // RootNode reads 2^32 tiles from what follows: an invalid bool
     "not a readable .vdb file: grid 'tsdf' root holds 4294967295 tiles of 17 bytes, more than "
     "the 9443 bytes left (byte 471)"},
    {"map_root_tile_state.vdb",  // a bool read from the byte 2
     "not a readable .vdb file: grid 'tsdf' root tile state 2 is neither 0 nor 1 (byte 495)"},
    {"map_root_child_count.vdb",  // RootNode allocates children it cannot read, leaks them
     "not a readable .vdb file: grid 'tsdf' root holds 1000 children of at least 8205 bytes, "
     "more than the 9443 bytes left (byte 475)"},
    {"map_upper_child_mask.vdb",  // 32768 lower nodes, then chunk sizes read past the end
     "not a readable .vdb file: grid 'tsdf' upper node at (0, 0, 0) has 32768 children of at "
     "least 1025 bytes, more than the 1214 bytes left (byte 491)"},
    {"map_truncated_topology.vdb",  // bloscFromStream allocates a size read past the end
     "not a readable .vdb file: grid 'tsdf' lower node at (0, 0, 0) chunk size of 8 bytes "
     "exceeds the 4 bytes left (byte 9733)"},
    {"map_lower_chunk_size_mismatch.vdb",  // bloscFromStream throws midway: the nodes leak
     "not a readable .vdb file: grid 'tsdf' lower node at (0, 0, 0) blosc chunk holds 4 bytes "
     "where 0 are expected (byte 9733)"},
    {"map_huge_blosc_chunk.vdb",  // bloscFromStream: new char[1 TB]
     "not a readable .vdb file: grid 'tsdf' leaf at (0, 0, 0) compressed chunk of "
     "1099511627776 bytes exceeds the 28 bytes left (byte 9886)"},
    {"map_huge_zip_chunk.vdb",  // unzipFromStream: new Bytef[4 GB]
     "not a readable .vdb file: grid 'tsdf' leaf at (0, 0, 0) compressed chunk of 4294967295 "
     "bytes exceeds the 12 bytes left (byte 9854)"},
    {"map_half_flag_mismatch.vdb",  // half floats read as full: a chunk size of 2^56, new[] fails
     "not a readable .vdb file: grid 'tsdf' metadata 'is_saved_as_half_float' says full floats, "
     "its type name half: OpenVDB would read its nodes at a size they were not written at (byte "
     "73)"},
    {"map_raw_chunk_overflow.vdb",  // bloscFromStream copies 28 raw bytes into a 12-byte buffer
     "not a readable .vdb file: grid 'tsdf' leaf at (0, 0, 0) raw chunk of 28 bytes where 12 "
     "are expected (byte 9886)"},
};
}  // namespace

TEST_CASE("maps written by save_map pass the .vdb check and load", "[grids][vdb_guard][map]") {
  for (const bool color : {false, true}) {
    INFO("color " << color);
    const fs::path path = pvdb::testing::fresh_dir("guard_map") / "map.vdb";
    pvdb::save_map(path, small_map(color));
    REQUIRE_NOTHROW(pvdb::check_vdb_file(path));
    const pvdb::MapFile loaded = pvdb::load_map(path);
    CHECK(loaded.grids.leaf_count() == 1);
    CHECK(loaded.grids.observed_voxel_count() == 3);
    CHECK(static_cast<bool>(loaded.grids.color) == color);
  }
}

TEST_CASE("save_map writes the same bytes for the same map, a content UUID", "[grids][map]") {
  const std::string first = saved_map_bytes(), again = saved_map_bytes();
  CHECK(first == again);
  pvdb::MapFile other = small_map(false);
  other.instances_json = "{\"instances\": []}";
  const fs::path path = pvdb::testing::fresh_dir("guard_other") / "map.vdb";
  pvdb::save_map(path, other);
  const std::string changed = pvdb::testing::read_text(path);
  // The UUID (after magic, versions and the offsets flag) follows the content and keeps its form.
  const std::string uuid = first.substr(21, 36), changed_uuid = changed.substr(21, 36);
  CHECK(uuid != changed_uuid);
  for (const std::string& u : {uuid, changed_uuid}) {
    INFO(u);
    for (std::size_t i = 0; i < u.size(); ++i) {
      const bool hyphen = i == 8 || i == 13 || i == 18 || i == 23;
      CHECK((hyphen ? u[i] == '-' : std::isxdigit(static_cast<unsigned char>(u[i])) != 0));
    }
  }
}

TEST_CASE("grids as OpenVDB's own writers store them pass the check", "[grids][vdb_guard]") {
  openvdb::initialize();
  // 300 leaves (so io::File's delayed-load masks are blosc-compressed), a root tile, an active
  // tile in an upper node, an affine transform, an instance grid and an empty grid.
  auto tsdf = openvdb::FloatGrid::create(0.15f);
  tsdf->setName("tsdf");
  for (int i = 0; i < 300; ++i) tsdf->tree().setValueOn(openvdb::Coord(8 * i, i % 7, -3), 0.01f);
  tsdf->tree().addTile(3, openvdb::Coord(-8192, 0, 0), 0.15f, true);
  auto instance = openvdb::Int32Grid::create(0);
  instance->setName("instance");
  instance->tree().setValueOn(openvdb::Coord(1, 2, 3), 7);
  instance->tree().addTile(1, openvdb::Coord(4096, 0, 0), 5, true);
  auto color = openvdb::Vec3SGrid::create();
  color->setName("color");
  color->tree().setValueOn(openvdb::Coord(-1, 2, 3), openvdb::Vec3s(1, 2, 3));
  openvdb::Mat4d affine = openvdb::Mat4d::identity();
  affine[0][1] = 0.3;
  affine.setTranslation(openvdb::Vec3d(1, 2, 3));
  color->setTransform(openvdb::math::Transform::createLinearTransform(affine));
  openvdb::GridBase::Ptr shared = tsdf->copyGrid();  // an instance: shares tsdf's tree
  shared->setName("tsdf_again");
  auto empty = openvdb::FloatGrid::create(2.0f);
  empty->setName("empty");
  const openvdb::GridPtrVec grids{tsdf, instance, color, shared, empty};
  openvdb::MetaMap meta;
  meta.insertMeta("flag", openvdb::BoolMetadata(true));
  meta.insertMeta("corner", openvdb::Vec3DMetadata(openvdb::Vec3d(1, 2, 3)));
  meta.insertMeta("pose", openvdb::Mat4SMetadata(openvdb::Mat4s::identity()));

  const fs::path dir = pvdb::testing::fresh_dir("guard_openvdb");
  using namespace openvdb::io;
  const std::uint32_t compressions[] = {COMPRESS_BLOSC | COMPRESS_ACTIVE_MASK,
                                        COMPRESS_ZIP | COMPRESS_ACTIVE_MASK, COMPRESS_BLOSC,
                                        COMPRESS_ZIP, COMPRESS_NONE};
  for (const bool half : {false, true}) {
    for (const auto& grid : grids) grid->setSaveFloatAsHalf(half);
    for (const std::uint32_t compression : compressions) {
      for (const bool offsets : {true, false}) {  // io::File, or io::Stream as save_map writes
        INFO("half " << half << ", compression " << compression << ", offsets " << offsets);
        const fs::path path = dir / "grids.vdb";
        if (offsets) {
          File file(path.string());
          file.setCompression(compression);
          file.write(grids, meta);
        } else {
          std::ofstream out(path, std::ios::binary);
          Stream stream(out);
          stream.setCompression(compression);
          stream.write(grids, meta);
        }
        REQUIRE_NOTHROW(pvdb::check_vdb_file(path));
        File file(path.string());
        file.open(false);
        CHECK(file.getGrids()->size() == grids.size());
      }
    }
  }
}

TEST_CASE("each field set wrong gives its error at its byte", "[grids][vdb_guard]") {
  const std::string good = saved_map_bytes();
  const FirstTree tree(good);
  const std::size_t size = good.size();

  SECTION("header") {
    std::string b = good;
    b[0] = 'X';
    CHECK(problem_of(b) == "no OpenVDB magic number at its start" + at_byte(0));
    CHECK(problem_of(good.substr(0, 5)) == "no OpenVDB magic number at its start" + at_byte(0));
    b = good;
    put<std::uint32_t>(b, 8, 225);
    CHECK(problem_of(b) ==
          "file format version 225 is not one of 222 to 224, those OpenVDB 10 reads and writes" +
              at_byte(8));
    b = good;
    b[20] = 2;
    CHECK(problem_of(b) == "grid offsets flag 2 is neither 0 nor 1" + at_byte(20));
    b = good;
    b[21 + 8] = 'x';
    CHECK(problem_of(b) == "UUID is not 8-4-4-4-12 hex digits" + at_byte(21));
  }
  SECTION("file metadata") {
    std::string b = good;
    put<std::uint32_t>(b, kHeaderBytes + 4, 0xFFFFFFFF);
    CHECK(problem_of(b) == "file metadata name of 4294967295 bytes exceeds the " +
                               std::to_string(size - kHeaderBytes - 8) + " bytes left" +
                               at_byte(kHeaderBytes + 4));
    b = good;
    const std::size_t size_at = after(good, "voxel_size") + 4 + 6;  // after the type "double"
    put<std::uint32_t>(b, size_at, 4);
    CHECK(problem_of(b) ==
          "file metadata 'voxel_size' of type double has 4 bytes, not 8" + at_byte(size_at));
  }
  SECTION("grid descriptor") {
    const std::size_t type_at = after(good, "tsdf");
    std::string b = good;
    b.replace(type_at + 4, 10, "Tree_flaot");
    CHECK(problem_of(b) ==
          "grid 'tsdf' has type 'Tree_flaot_5_4_3', not a tree a map holds (Tree_float_5_4_3, "
          "Tree_int32_5_4_3 or Tree_vec3s_5_4_3)" +
              at_byte(type_at));
    const std::size_t count_at = after(good, "tsdf") - 12;  // the grid count, the name's length
    b = good;
    put<std::int32_t>(b, count_at, -1);
    CHECK(problem_of(b) == "grid count -1 is negative" + at_byte(count_at));
    const std::size_t flags_at = type_at + 4 + 16 + 4 + 3 * 8;  // type, parent, 3 positions
    b = good;
    put<std::uint32_t>(b, flags_at, got<std::uint32_t>(good, flags_at) | 0x10);
    CHECK(problem_of(b) ==
          "grid 'tsdf' compression flags 22 hold unknown bits" + at_byte(flags_at));
  }
  SECTION("transform") {
    const std::size_t name_at = after(good, "UniformScaleMap") - 15;
    std::string b = good;
    b[name_at + 14] = 'q';
    CHECK(problem_of(b) ==
          "grid 'tsdf' transform 'UniformScaleMaq' is not a linear map OpenVDB "
          "writes" +
              at_byte(name_at - 4));
    b = good;
    put<double>(b, name_at + 15 + 8, std::numeric_limits<double>::quiet_NaN());
    CHECK(problem_of(b) ==
          "grid 'tsdf' transform UniformScaleMap holds a value that is not finite" +
              at_byte(name_at + 15));
  }
  SECTION("root") {
    std::string b = good;
    put<std::int32_t>(b, tree.topology, 2);
    CHECK(problem_of(b) == "grid 'tsdf' tree has 2 buffers, not 1" + at_byte(tree.topology));
    b = good;
    put<std::uint32_t>(b, tree.topology + 12, 1000);
    CHECK(problem_of(b) ==
          "grid 'tsdf' root holds 1000 children of at least 8205 bytes, more "
          "than the " +
              std::to_string(size - tree.upper) + " bytes left" + at_byte(tree.topology + 12));
    b = good;
    put<std::int32_t>(b, tree.upper, 8);
    CHECK(problem_of(b) == "grid 'tsdf' root child origin (8, 0, 0) is not a multiple of 4096" +
                               at_byte(tree.upper));
  }
  SECTION("internal nodes") {
    std::string b = good;
    b[tree.upper + 12 + 4096] |= 1;  // a tile where the child is
    CHECK(problem_of(b) ==
          "grid 'tsdf' upper node at (0, 0, 0) has a child and an active tile "
          "at one place" +
              at_byte(tree.upper + 12 + 4096));
    b = good;
    b[tree.upper_flag] = 7;
    CHECK(problem_of(b) ==
          "grid 'tsdf' upper node at (0, 0, 0) value array flag 7 is not one "
          "OpenVDB writes (0 to 6)" +
              at_byte(tree.upper_flag));
    b = good;
    put<std::int64_t>(b, tree.upper_flag + 1, 0xFFFFFFFF);
    CHECK(problem_of(b) ==
          "grid 'tsdf' upper node at (0, 0, 0) compressed chunk of 4294967295 "
          "bytes exceeds the " +
              std::to_string(size - tree.upper_flag - 9) + " bytes left" +
              at_byte(tree.upper_flag + 1));
    b = good;
    put<std::int64_t>(b, tree.upper_flag + 1, -8);
    CHECK(problem_of(b) ==
          "grid 'tsdf' upper node at (0, 0, 0) raw chunk of 8 bytes where 0 are "
          "expected" +
              at_byte(tree.upper_flag + 1));
    b = good;
    b.replace(tree.lower, 512, 512, '\xff');  // 4096 leaves, where the file holds one
    const std::size_t lower_chunk = tree.lower + 2 * 512 + 1;
    const std::size_t left = size - lower_chunk - 8 - FirstTree::chunk_bytes(good, lower_chunk);
    CHECK(problem_of(b) ==
          "grid 'tsdf' lower node at (0, 0, 0) has 4096 children of at least 64 "
          "bytes, more than the " +
              std::to_string(left) + " bytes left" + at_byte(tree.lower));
  }
  SECTION("leaf buffers") {
    // The blosc chunk of the first leaf: 3 active floats, a 16-byte header then 12 bytes.
    const std::size_t chunk_at = tree.leaf_buffer + 64 + 1;
    REQUIRE(got<std::int64_t>(good, chunk_at) == 28);
    std::string b = good;
    put<std::uint32_t>(b, chunk_at + 8 + 4, 16);  // the header's uncompressed size
    CHECK(problem_of(b) ==
          "grid 'tsdf' leaf at (0, 0, 0) blosc chunk holds 16 bytes where 12 "
          "are expected" +
              at_byte(chunk_at));
    b = good;
    put<std::uint32_t>(b, chunk_at + 8 + 12, 29);  // the header's compressed size
    CHECK(problem_of(b) ==
          "grid 'tsdf' leaf at (0, 0, 0) blosc chunk of 28 bytes has no valid "
          "blosc header" +
              at_byte(chunk_at));
    b = good;
    b[tree.leaf_buffer + 64] = 6;  // all 512 values stored, where the chunk holds 3
    CHECK(problem_of(b) ==
          "grid 'tsdf' leaf at (0, 0, 0) blosc chunk holds 12 bytes where 2048 "
          "are expected" +
              at_byte(chunk_at));
  }
  SECTION("end of file") {
    CHECK(problem_of(good + "xyz") == "3 bytes follow the last grid" + at_byte(size));
    CHECK(problem_of(good.substr(0, tree.upper + 100)) ==
          "grid 'tsdf' root holds 1 child of at least 8205 bytes, more than the 100 bytes left" +
              at_byte(tree.topology + 12));
    CHECK(problem_of(good.substr(0, tree.leaf_buffer + 10)) ==
          "grid 'tsdf' leaf at (0, 0, 0) buffer value mask of 64 bytes exceeds the 10 bytes left" +
              at_byte(tree.leaf_buffer));
  }
}

TEST_CASE("a grid's half-float metadata must agree with its type name", "[grids][vdb_guard]") {
  // OpenVDB reads a grid's nodes at the size is_saved_as_half_float says, its delayed loads at
  // the size of the type name's suffix: a file where they disagree is misread (a chunk size read
  // from inside a value array).
  openvdb::initialize();
  for (const bool half : {false, true}) {
    INFO("written as half " << half);
    auto tsdf = openvdb::FloatGrid::create(0.15f);
    tsdf->setName("tsdf");
    for (int i = 0; i < 3; ++i) tsdf->tree().setValueOn(openvdb::Coord(i, 0, 0), 0.01f * i);
    tsdf->setSaveFloatAsHalf(half);  // the bool metadata, in both cases
    std::ostringstream out;
    openvdb::io::Stream(out).write(openvdb::GridPtrVec{tsdf});
    const std::string good = out.str();
    const fs::path path = pvdb::testing::scratch_root() / "guard_half.vdb";
    pvdb::testing::write_text(path, good);
    REQUIRE_NOTHROW(pvdb::check_vdb_file(path));

    const std::size_t value_at = after(good, "is_saved_as_half_float") + 4 + 4 + 4;
    REQUIRE(good.substr(value_at - 8, 4) == "bool");
    REQUIRE(good[value_at] == static_cast<char>(half));
    std::string b = good;
    b[value_at] = static_cast<char>(!half);
    const std::size_t type_at = after(good, "tsdf");
    CHECK(problem_of(b) == std::string("grid 'tsdf' metadata 'is_saved_as_half_float' says ") +
                               (half ? "full" : "half") + " floats, its type name " +
                               (half ? "half" : "full") +
                               ": OpenVDB would read its nodes at a size they were not written at" +
                               at_byte(type_at));
    b = good;
    b.replace(value_at - 8, 4, "int8");  // an int8 of 1 would also read as true
    CHECK(problem_of(b) ==
          "grid 'tsdf' metadata 'is_saved_as_half_float' has type 'int8', not the bool OpenVDB "
          "writes" +
              at_byte(value_at - 4));
  }
}

TEST_CASE("zip chunks must inflate to the node's values", "[grids][vdb_guard]") {
  openvdb::initialize();
  auto tsdf = openvdb::FloatGrid::create(0.15f);
  tsdf->setName("tsdf");
  tsdf->setTransform(openvdb::math::Transform::createLinearTransform(0.05));
  tsdf->tree().touchLeaf(openvdb::Coord(0))->setValuesOn();  // 512 equal values: they deflate
  std::ostringstream out;
  openvdb::io::Stream stream(out);
  stream.setCompression(openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK);
  stream.write(openvdb::GridPtrVec{tsdf});
  const std::string good = out.str();
  const std::size_t chunk_at = FirstTree(good).leaf_buffer + 64 + 1;
  const auto stored = got<std::int64_t>(good, chunk_at);
  REQUIRE(stored > 0);
  REQUIRE(stored < 2048);
  std::string b = good;
  b[chunk_at + 8 + stored / 2] ^= 0x55;
  CHECK(problem_of(b) == "grid 'tsdf' leaf at (0, 0, 0) zip chunk of " + std::to_string(stored) +
                             " bytes does not inflate to the 2048 bytes expected" +
                             at_byte(chunk_at));
}

TEST_CASE("io::File descriptors: stream positions and instance parents", "[grids][vdb_guard]") {
  openvdb::initialize();
  auto tsdf = openvdb::FloatGrid::create(0.15f);
  tsdf->setName("tsdf");
  tsdf->tree().setValueOn(openvdb::Coord(0), 0.0f);
  openvdb::GridBase::Ptr shared = tsdf->copyGrid();
  shared->setName("copy");
  const fs::path path = pvdb::testing::fresh_dir("guard_file") / "grids.vdb";
  openvdb::io::File(path.string()).write(openvdb::GridPtrVec{tsdf, shared});
  const std::string good = pvdb::testing::read_text(path);
  REQUIRE_NOTHROW(pvdb::check_vdb_file(path));

  const std::size_t grid_pos_at = after(good, "Tree_float_5_4_3") + 4;  // after the parent ""
  std::string b = good;
  put<std::int64_t>(b, grid_pos_at, got<std::int64_t>(good, grid_pos_at) + 1);
  CHECK(problem_of(b) == "grid 'tsdf' descriptor puts its start at byte " +
                             std::to_string(grid_pos_at + 25) + ", not " +
                             std::to_string(grid_pos_at + 24) + at_byte(grid_pos_at));
  b = good;
  put<std::int64_t>(b, grid_pos_at + 16, got<std::int64_t>(good, grid_pos_at + 16) - 1);
  CHECK(problem_of(b) == "grid 'tsdf' descriptor puts its end at byte " +
                             std::to_string(got<std::int64_t>(good, grid_pos_at + 16) - 1) +
                             ", not " + std::to_string(got<std::int64_t>(good, grid_pos_at + 16)) +
                             at_byte(grid_pos_at + 16));
  const std::size_t parent_at = after(good, "copy") + 4 + 16;  // after the type name
  b = good;
  b[parent_at + 4 + 3] = 'x';  // the parent "tsdf" becomes "tsdx"
  CHECK(problem_of(b) ==
        "grid 'copy' is an instance of 'tsdx', which the file does not hold as a "
        "grid of its type" +
            at_byte(parent_at));
}

TEST_CASE("bad .vdb maps give one clear InputError", "[grids][bad]") {
  for (const Case& c : kMapCases) {
    INFO(c.file);
    const fs::path path = kBad / c.file;
    CHECK(error_of([&] { pvdb::load_map(path); }) == path.string() + ": " + c.message);
  }
}

TEST_CASE("every map regression input has a test", "[grids][bad]") {
  std::set<std::string> listed;
  for (const Case& c : kMapCases) listed.insert(c.file);
  std::set<std::string> present;
  for (const auto& entry : fs::directory_iterator(kBad)) {
    const std::string name = entry.path().filename();
    if (name.rfind("map_", 0) == 0) present.insert(name);
  }
  CHECK(present == listed);
}

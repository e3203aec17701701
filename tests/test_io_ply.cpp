// PLY reading: binary (both byte orders) and ascii, any property set, faces, errors.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "io/error.h"
#include "io/ply.h"

namespace fs = std::filesystem;
using pvdb::read_ply_data;

namespace {
fs::path temp_file(const std::string& name, const std::string& content) {
  const fs::path dir = fs::temp_directory_path() / "pvdb_test_io_ply";
  fs::create_directories(dir);
  const fs::path path = dir / name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}

template <typename T>
std::string bytes(T value, bool big_endian = false) {
  std::string s(sizeof(T), '\0');
  std::memcpy(s.data(), &value, sizeof(T));
  if (big_endian) std::reverse(s.begin(), s.end());
  return s;
}

std::string error_of(const fs::path& path) {
  try {
    read_ply_data(path);
  } catch (const pvdb::InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("write_ply output reads back identically", "[io][ply]") {
  pvdb::Mesh mesh;
  mesh.vertices = {{0.f, 1.f, 2.f}, {-1.5f, 0.25f, 3.f}, {1e-3f, -7.f, 0.5f}};
  mesh.colors = {{{1, 2, 3}}, {{255, 0, 128}}, {{9, 8, 7}}};
  mesh.instances = {0, 17, -3};
  mesh.labels = {5, 0, 39};
  mesh.faces = {{{0, 1, 2}}, {{2, 1, 0}}};
  const fs::path path = fs::temp_directory_path() / "pvdb_test_io_ply_roundtrip.ply";
  pvdb::write_ply(path, mesh);
  const pvdb::Mesh back = pvdb::read_ply(path);
  CHECK(back.vertices == mesh.vertices);
  CHECK(back.colors == mesh.colors);
  CHECK(back.instances == mesh.instances);
  CHECK(back.labels == mesh.labels);
  CHECK(back.faces == mesh.faces);
}

TEST_CASE("ascii PLY with extra properties, a vertex list and a quad", "[io][ply]") {
  const fs::path path = temp_file("ascii.ply",
                                  "ply\r\nformat ascii 1.0\r\ncomment hand made\r\n"
                                  "element vertex 4\r\n"
                                  "property double nx\r\nproperty float x\r\nproperty float y\r\n"
                                  "property float z\r\nproperty list uchar int extra\r\n"
                                  "property int objectId\r\nproperty ushort label\r\n"
                                  "element face 2\r\nproperty list int uint vertex_indices\r\n"
                                  "property uchar flags\r\nend_header\r\n"
                                  "0.5 0 0 0 2 9 9 4 7\n"
                                  "0.5 1 0 0 0 5 7\n"
                                  "0.5 1 1 0 1 3 6 3\n"
                                  "+0.5 0 1 -2.5e-1 0 -1 65535\n"
                                  "4 0 1 2 3 1\n"
                                  "2 0 1 0\n");
  const pvdb::PlyData data = read_ply_data(path);
  CHECK(data.vertex_count == 4);
  CHECK(data.vertex_property_names ==
        std::vector<std::string>{"nx", "x", "y", "z", "objectId", "label"});
  REQUIRE(data.find("objectId"));
  CHECK(*data.find("objectId") == std::vector<double>{4, 5, 6, -1});
  CHECK(*data.find("z") == std::vector<double>{0, 0, 0, -0.25});
  CHECK(data.find("extra") == nullptr);  // lists are skipped
  // the quad is fan-triangulated, the 2-vertex face gives none
  CHECK(data.triangles == std::vector<std::array<std::int32_t, 3>>{{{0, 1, 2}}, {{0, 2, 3}}});
  const pvdb::Mesh mesh = pvdb::read_ply(path);
  CHECK(mesh.vertices[2] == Eigen::Vector3f(1, 1, 0));
  CHECK(mesh.colors.empty());
  CHECK(mesh.instances.empty());
  CHECK(mesh.labels == std::vector<std::int32_t>{7, 7, 3, 65535});
}

TEST_CASE("binary big endian PLY with a skipped element and uint indices", "[io][ply]") {
  std::string body;
  for (int i = 0; i < 3; ++i) {
    body += bytes<float>(static_cast<float>(i), true) + bytes<float>(2.f * i, true) +
            bytes<float>(-1.f, true) +
            bytes<std::uint16_t>(static_cast<std::uint16_t>(300 + i), true);
  }
  body += bytes<std::int32_t>(7, true) + bytes<double>(1.0, true);  // two "edge" rows of int+double
  body += bytes<std::int32_t>(8, true) + bytes<double>(2.0, true);
  body += bytes<std::uint8_t>(3) + bytes<std::uint32_t>(2, true) + bytes<std::uint32_t>(0, true) +
          bytes<std::uint32_t>(1, true);
  const fs::path path =
      temp_file("big.ply",
                "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\n"
                "property float y\nproperty float z\nproperty ushort label\nelement edge 2\n"
                "property int vertex1\nproperty double weight\nelement face 1\n"
                "property list uchar uint vertex_indices\nend_header\n" +
                    body);
  const pvdb::Mesh mesh = pvdb::read_ply(path);
  REQUIRE(mesh.vertices.size() == 3);
  CHECK(mesh.vertices[2] == Eigen::Vector3f(2, 4, -1));
  CHECK(mesh.labels == std::vector<std::int32_t>{300, 301, 302});
  CHECK(mesh.faces == std::vector<std::array<std::int32_t, 3>>{{{2, 0, 1}}});
}

TEST_CASE("malformed PLY files give one-line errors naming the file", "[io][ply]") {
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  std::string body;
  for (int i = 0; i < 6; ++i) body += bytes<float>(1.f);
  const std::string face = bytes<std::uint8_t>(3) + bytes<std::int32_t>(0) +
                           bytes<std::int32_t>(1) + bytes<std::int32_t>(1);
  REQUIRE(error_of(temp_file("ok.ply", header + body + face)).empty());

  const fs::path truncated = temp_file("truncated.ply", header + body.substr(0, 17));
  CHECK_THAT(error_of(truncated), Catch::Contains(truncated.string()) &&
                                      Catch::Contains("truncated binary data") &&
                                      Catch::Contains("element 'vertex' row 1"));
  CHECK_THAT(error_of(temp_file("truncated_face.ply", header + body + face.substr(0, 7))),
             Catch::Contains("truncated binary data in element 'face'"));
  const std::string bad_face = bytes<std::uint8_t>(3) + bytes<std::int32_t>(0) +
                               bytes<std::int32_t>(1) + bytes<std::int32_t>(2);
  CHECK_THAT(error_of(temp_file("index.ply", header + body + bad_face)),
             Catch::Contains("vertex index 2 outside 0..2"));
  CHECK_THAT(error_of(temp_file("magic.ply", "plx\n" + header.substr(4) + body + face)),
             Catch::Contains("not a PLY file"));
  CHECK_THAT(error_of(temp_file("noend.ply", "ply\nformat ascii 1.0\nelement vertex 0\n")),
             Catch::Contains("no end_header"));
  CHECK_THAT(error_of(temp_file("type.ply",
                                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float16 x\n"
                                "end_header\n1\n")),
             Catch::Contains("line 4") && Catch::Contains("known type"));
  CHECK_THAT(
      error_of(temp_file("format.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n")),
      Catch::Contains("unknown format"));
  CHECK_THAT(error_of(temp_file("word.ply",
                                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                                "end_header\nabc\n")),
             Catch::Contains("non-numeric ascii value"));
  CHECK_THAT(error_of(temp_file("short.ply",
                                "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                                "end_header\n1\n")),
             Catch::Contains("truncated ascii data in element 'vertex' row 1"));
  // a list length the remaining data cannot hold is refused before any entry is read
  CHECK_THAT(error_of(temp_file("long_list.ply",
                                "ply\nformat ascii 1.0\nelement thing 1\n"
                                "property list uchar int ids\nend_header\n9 1 2\n")),
             Catch::Contains("bad list length in element 'thing' row 0"));
  CHECK_THAT(error_of(fs::temp_directory_path() / "pvdb_no_such_file.ply"),
             Catch::Contains("cannot open"));
  const fs::path no_xyz = temp_file("noxyz.ply",
                                    "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                                    "end_header\n1\n");
  CHECK_THROWS_WITH(pvdb::read_ply(no_xyz), Catch::Contains("no vertex properties x y z"));
  // every message is a single line
  CHECK(error_of(truncated).find('\n') == std::string::npos);
}

TEST_CASE("the real ScanNet scene0000_00 meshes read completely", "[io][ply][data]") {
  const fs::path dir = fs::path(PVDB_SHARED_DATA) / "scannet-scene0000_00-gt";
  if (!fs::exists(dir)) {
    WARN("skipped: " << dir << " is absent");
    return;
  }
  const pvdb::Mesh mesh = pvdb::read_ply(dir / "scene0000_00_vh_clean_2.ply");
  CHECK(mesh.vertices.size() == 81369);
  CHECK(mesh.faces.size() == 153587);
  CHECK(mesh.colors.size() == 81369);
  const pvdb::PlyData labels = read_ply_data(dir / "scene0000_00_vh_clean_2.labels.ply");
  CHECK(labels.vertex_count == 81369);
  CHECK(labels.triangles.size() == 153587);
  CHECK(labels.vertex_property_names ==
        std::vector<std::string>{"x", "y", "z", "red", "green", "blue", "alpha", "label"});
  // both files describe the same vertices
  const auto& x = *labels.find("x");
  for (std::size_t i = 0; i < 81369; i += 997)
    CHECK(static_cast<float>(x[i]) == mesh.vertices[i].x());
  // a v1 raw category id per vertex: non-negative integers
  for (double l : *labels.find("label")) REQUIRE((l >= 0 && l == std::floor(l)));
}

#include "grids/map_file.h"

#include <openvdb/io/Stream.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ostream>
#include <streambuf>

#include "grids/vdb_guard.h"
#include "io/atomic_file.h"
#include "io/error.h"

namespace pvdb {
namespace fs = std::filesystem;

namespace {
// Where OpenVDB's header keeps the file's UUID (36 ASCII characters): after the magic number
// (8 bytes), the file version and the library's major and minor versions (4 bytes each) and the
// grid-offsets flag (1 byte).
constexpr std::streamoff kUuidOffset = 21;
constexpr std::size_t kUuidLength = 36;

// Passes every byte on to `sink` and hashes all but the UUID (FNV-1a, two 64-bit lanes).
class HashingBuffer : public std::streambuf {
 public:
  explicit HashingBuffer(std::streambuf* sink) : sink_(sink) {}
  // "xxxxxxxx-xxxx-5xxx-8xxx-xxxxxxxxxxxx" from the hash (a name-based UUID layout).
  std::string uuid() const {
    char text[kUuidLength + 1];
    const std::uint64_t a = lanes_[0], b = lanes_[1];
    std::snprintf(text, sizeof text, "%08x-%04x-5%03x-8%03x-%012llx",
                  static_cast<unsigned>(a >> 32), static_cast<unsigned>((a >> 16) & 0xffff),
                  static_cast<unsigned>(a & 0xfff), static_cast<unsigned>((b >> 48) & 0xfff),
                  static_cast<unsigned long long>(b & 0xffffffffffffULL));
    return text;
  }

 protected:
  int_type overflow(int_type c) override {
    if (traits_type::eq_int_type(c, traits_type::eof())) return traits_type::not_eof(c);
    const char byte = traits_type::to_char_type(c);
    return xsputn(&byte, 1) == 1 ? c : traits_type::eof();
  }
  std::streamsize xsputn(const char* data, std::streamsize n) override {
    for (std::streamsize i = 0; i < n; ++i, ++position_) {
      if (position_ >= kUuidOffset && position_ < kUuidOffset + std::streamoff(kUuidLength))
        continue;
      const auto byte = static_cast<unsigned char>(data[i]);
      lanes_[0] = (lanes_[0] ^ byte) * 0x100000001b3ULL;
      lanes_[1] = (lanes_[1] ^ byte) * 0x100000001b3ULL;
    }
    return sink_->sputn(data, n);
  }
  int sync() override { return sink_->pubsync(); }

 private:
  std::streambuf* sink_;
  std::streamoff position_ = 0;
  std::array<std::uint64_t, 2> lanes_{0xcbf29ce484222325ULL, 0x84222325cbf29ce4ULL};
};
}  // namespace

void save_map(const fs::path& path, const MapFile& map) {
  const MapGrids& g = map.grids;
  // The instance ids go to disk as a float grid (exact for ids below 2^24): Debian's pyopenvdb
  // wraps only bool, float and Vec3s grids, and the file must open in OpenVDB's own Python module.
  openvdb::FloatGrid::Ptr instance_on_disk =
      openvdb::FloatGrid::create(openvdb::FloatTree::Ptr(new openvdb::FloatTree(g.instance->tree())));
  instance_on_disk->setName("instance");
  instance_on_disk->setTransform(g.instance->transform().copy());
  openvdb::GridPtrVec grids{g.tsdf, g.weight, instance_on_disk, g.instance_weight};
  if (g.color) grids.push_back(g.color);
  openvdb::MetaMap meta;
  meta.insertMeta("voxel_size", openvdb::DoubleMetadata(g.settings.voxel_size));
  meta.insertMeta("truncation", openvdb::DoubleMetadata(g.settings.truncation));
  meta.insertMeta("format_version", openvdb::Int32Metadata(kMapFormatVersion));
  meta.insertMeta("writer", openvdb::StringMetadata("PanopticVDB"));
  meta.insertMeta("instance_encoding", openvdb::StringMetadata("float32 holding integer ids"));
  meta.insertMeta("options", openvdb::StringMetadata(map.options_json));
  meta.insertMeta("instances", openvdb::StringMetadata(map.instances_json));
  // Through our checked stream: OpenVDB's io::File ignores stream failures (a full disk would
  // leave a cut-short file without an error); write_atomically reports them. OpenVDB stamps each
  // file with a random UUID; ours is a hash of the content, so the same map gives the same bytes.
  write_atomically(path, [&](std::ostream& out) {
    HashingBuffer hashing(out.rdbuf());
    std::ostream hashed(&hashing);
    try {
      openvdb::io::Stream(hashed).write(grids, meta);
    } catch (const openvdb::Exception& e) {
      throw InputError(path.string(), std::string("cannot write map: ") + e.what());
    }
    hashed.flush();
    if (!hashed) throw InputError(path.string(), "write failed (disk full?)");
    const std::streampos end = out.tellp();
    out.seekp(kUuidOffset);
    out.write(hashing.uuid().data(), kUuidLength);
    out.seekp(end);
  });
}

namespace {
template <typename GridT>
typename GridT::Ptr require_grid(const openvdb::GridPtrVecPtr& grids, const std::string& name,
                                 const fs::path& path) {
  for (const auto& g : *grids) {
    if (g->getName() != name) continue;
    auto typed = openvdb::gridPtrCast<GridT>(g);
    if (!typed) throw InputError(path.string(), "grid '" + name + "' has the wrong value type");
    return typed;
  }
  throw InputError(path.string(), "map lacks the '" + name + "' grid (not a PanopticVDB map?)");
}

// The instance grid as written by save_map (float holding integer ids) or as an int32 grid.
openvdb::Int32Grid::Ptr read_instance_grid(const openvdb::GridPtrVecPtr& grids, const fs::path& path) {
  for (const auto& g : *grids) {
    if (g->getName() != "instance") continue;
    if (auto ints = openvdb::gridPtrCast<openvdb::Int32Grid>(g)) return ints;
    auto floats = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
    if (!floats) throw InputError(path.string(), "grid 'instance' must hold int32 or float ids");
    for (auto it = floats->cbeginValueOn(); it; ++it) {
      const float v = *it;
      if (!(v >= 0 && v < 16777216.0f) || v != std::floor(v))
        throw InputError(path.string(), "grid 'instance' holds a value that is not an instance id");
    }
    auto ints = openvdb::Int32Grid::create(openvdb::Int32Tree::Ptr(new openvdb::Int32Tree(floats->tree())));
    ints->setName("instance");
    ints->setTransform(floats->transform().copy());
    return ints;
  }
  throw InputError(path.string(), "map lacks the 'instance' grid (not a PanopticVDB map?)");
}

template <typename MetaT>
auto require_meta(const openvdb::MetaMap& meta, const std::string& name, const fs::path& path) {
  auto m = meta.getMetadata<MetaT>(name);
  if (!m) throw InputError(path.string(), "map lacks the '" + name + "' metadata");
  return m->value();
}
}  // namespace

MapFile load_map(const fs::path& path) {
  openvdb::initialize();
  if (!fs::exists(path)) throw MissingInputError(path.string(), "map file is missing");
  // OpenVDB's reader trusts the file's lengths and counts (it allocates what they say and leaks
  // the nodes it was reading when it throws): check everything it will read first.
  check_vdb_file(path);
  openvdb::GridPtrVecPtr grids;
  openvdb::MetaMap::Ptr meta;
  try {
    openvdb::io::File file(path.string());
    file.open(false);
    grids = file.getGrids();
    meta = file.getMetadata();
    file.close();
  } catch (const openvdb::Exception& e) {
    throw InputError(path.string(), std::string("not a readable .vdb file: ") + e.what());
  }
  MapFile map;
  const int version = require_meta<openvdb::Int32Metadata>(*meta, "format_version", path);
  if (version > kMapFormatVersion) {
    throw InputError(path.string(), "map format version " + std::to_string(version) +
                                        " is newer than this build reads (" +
                                        std::to_string(kMapFormatVersion) + ")");
  }
  map.grids.settings.voxel_size = require_meta<openvdb::DoubleMetadata>(*meta, "voxel_size", path);
  map.grids.settings.truncation = require_meta<openvdb::DoubleMetadata>(*meta, "truncation", path);
  map.grids.tsdf = require_grid<openvdb::FloatGrid>(grids, "tsdf", path);
  map.grids.weight = require_grid<openvdb::FloatGrid>(grids, "weight", path);
  map.grids.instance = read_instance_grid(grids, path);
  map.grids.instance_weight = require_grid<openvdb::FloatGrid>(grids, "instance_weight", path);
  for (const auto& g : *grids) {
    if (g->getName() == "color") map.grids.color = openvdb::gridPtrCast<openvdb::Vec3SGrid>(g);
  }
  map.grids.settings.with_color = static_cast<bool>(map.grids.color);
  if (auto m = meta->getMetadata<openvdb::StringMetadata>("options")) map.options_json = m->value();
  if (auto m = meta->getMetadata<openvdb::StringMetadata>("instances"))
    map.instances_json = m->value();
  const std::size_t leaves = map.grids.tsdf->tree().leafCount();
  if (map.grids.weight->tree().leafCount() != leaves ||
      map.grids.instance->tree().leafCount() != leaves ||
      map.grids.instance_weight->tree().leafCount() != leaves) {
    throw InputError(path.string(), "map grids do not share one topology");
  }
  return map;
}

}  // namespace pvdb

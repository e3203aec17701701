#include "grids/vdb_guard.h"

#include <blosc.h>
#include <fcntl.h>
#include <openvdb/io/Compression.h>
#include <openvdb/io/DelayedLoadMetadata.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/math/Maps.h>
#include <openvdb/openvdb.h>
#include <openvdb/points/StreamCompression.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <vector>

#include "io/error.h"

namespace pvdb {
namespace fs = std::filesystem;

namespace {
// The node types of every tree a map holds (5-4-3, whatever the value type).
using UpperNode = openvdb::FloatTree::RootNodeType::ChildNodeType;
using LowerNode = UpperNode::ChildNodeType;
using LeafNode = LowerNode::ChildNodeType;
constexpr std::size_t kCoordBytes = 3 * sizeof(std::int32_t);
template <typename NodeT>
constexpr std::size_t kMaskBytes = NodeT::NUM_VALUES / 8;  // a node mask on disk

// A file's bytes, mapped read-only.
class MappedFile {
 public:
  explicit MappedFile(const fs::path& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0)
      throw InputError(path.string(), std::string("cannot read map: ") + std::strerror(errno));
    struct stat info {};
    if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
      ::close(fd);
      throw InputError(path.string(), "not a readable .vdb file: not a regular file");
    }
    size_ = static_cast<std::size_t>(info.st_size);
    if (size_ > 0) {
      void* data = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
      const int error = errno;
      ::close(fd);
      if (data == MAP_FAILED)
        throw InputError(path.string(), std::string("cannot read map: ") + std::strerror(error));
      data_ = static_cast<const std::uint8_t*>(data);
    } else {
      ::close(fd);
    }
  }
  ~MappedFile() {
    if (data_) ::munmap(const_cast<std::uint8_t*>(data_), size_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const std::uint8_t* data() const { return data_; }
  std::size_t size() const { return size_; }

 private:
  const std::uint8_t* data_ = nullptr;
  std::size_t size_ = 0;
};

// How a tree's values lie in the file: full size in the root and as inactive values, and
// `stored_bytes` each in the (compressed) value arrays, which hold half floats for a grid saved
// as half. OpenVDB's half reader reads nothing at all for an array of no values.
struct ValueLayout {
  std::size_t value_bytes = 0;
  std::size_t stored_bytes = 0;
  bool half = false;
};

template <typename TreeT>
bool match_tree(const std::string& type, bool half, ValueLayout& layout) {
  if (type != TreeT::treeType()) return false;
  using Value = typename TreeT::ValueType;
  using Half = openvdb::io::RealToHalf<Value>;
  layout.half = half && Half::isReal;
  layout.value_bytes = sizeof(Value);
  layout.stored_bytes = layout.half ? sizeof(typename Half::HalfT) : sizeof(Value);
  return true;
}

// Printable for a one-line message: other bytes become '?', long names are cut.
std::string shown(const std::string& s) {
  std::string out;
  for (const char c : s.substr(0, 64)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (s.size() > 64) out += "...";
  return out;
}

std::string str(const openvdb::Coord& c) {
  return "(" + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " + std::to_string(c.z()) +
         ")";
}

// "1 byte", "2 bytes".
std::string count_of(std::uint64_t n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}
std::string bytes(std::uint64_t n) { return count_of(n, "byte", "bytes"); }

std::size_t count_on(const std::uint8_t* mask, std::size_t mask_bytes) {
  std::size_t on = 0;
  for (std::size_t i = 0; i < mask_bytes; i += sizeof(std::uint64_t)) {
    std::uint64_t word;
    std::memcpy(&word, mask + i, sizeof(word));
    on += static_cast<std::size_t>(__builtin_popcountll(word));
  }
  return on;
}

// Registered metadata types of a fixed size: OpenVDB reads exactly that many bytes, whatever
// size the file states.
template <typename T>
std::pair<std::string, std::uint32_t> fixed() {
  return {openvdb::TypedMetadata<T>::staticTypeName(), sizeof(T)};
}
const std::vector<std::pair<std::string, std::uint32_t>>& fixed_metadata() {
  static const std::vector<std::pair<std::string, std::uint32_t>> types = {
      fixed<bool>(),
      fixed<double>(),
      fixed<float>(),
      fixed<std::int32_t>(),
      fixed<std::int64_t>(),
      fixed<openvdb::Vec2i>(),
      fixed<openvdb::Vec2s>(),
      fixed<openvdb::Vec2d>(),
      fixed<openvdb::Vec3i>(),
      fixed<openvdb::Vec3s>(),
      fixed<openvdb::Vec3d>(),
      fixed<openvdb::Vec4i>(),
      fixed<openvdb::Vec4s>(),
      fixed<openvdb::Vec4d>(),
      fixed<openvdb::Mat4s>(),
      fixed<openvdb::Mat4d>(),
      // Point index types, registered as Int32/Int64 metadata.
      {openvdb::typeNameAsString<openvdb::PointIndex32>(), sizeof(std::int32_t)},
      {openvdb::typeNameAsString<openvdb::PointIndex64>(), sizeof(std::int64_t)},
      {openvdb::typeNameAsString<openvdb::PointDataIndex32>(), sizeof(std::int32_t)},
      {openvdb::typeNameAsString<openvdb::PointDataIndex64>(), sizeof(std::int64_t)},
  };
  return types;
}

// The linear maps OpenVDB writes, with the bytes each reads.
const std::vector<std::pair<std::string, std::size_t>>& linear_maps() {
  using namespace openvdb::math;
  static const std::vector<std::pair<std::string, std::size_t>> maps = {
      {AffineMap::mapType(), sizeof(Mat4d)},
      {UnitaryMap::mapType(), sizeof(Mat4d)},
      {ScaleMap::mapType(), 5 * sizeof(Vec3d)},
      {UniformScaleMap::mapType(), 5 * sizeof(Vec3d)},
      {TranslationMap::mapType(), sizeof(Vec3d)},
      {ScaleTranslateMap::mapType(), 6 * sizeof(Vec3d)},
      {UniformScaleTranslateMap::mapType(), 6 * sizeof(Vec3d)},
  };
  return maps;
}

struct Descriptor {
  std::string name;  // unique name, as the file holds it
  std::string shown_name;
  std::string type;  // tree type, without the half float suffix
  std::string parent;
  std::size_t parent_at = 0;
};

// Follows the file as OpenVDB 10's io::File::open() then getGrids() read it (io/Archive.cc,
// io/File.cc, io/GridDescriptor.cc, MetaMap.cc, math/Transform.cc and the readTopology /
// readBuffers of RootNode, InternalNode, LeafNode and io::readCompressedValues), claiming every
// byte they read; the first problem throws.
class Walker {
 public:
  Walker(const fs::path& path, const std::uint8_t* data, std::size_t size)
      : path_(path), data_(data), size_(size), end_(size) {}

  void walk() {
    header();
    where_ = "file ";
    meta_map();
    where_.clear();
    const auto count = get<std::int32_t>("grid count");
    if (count < 0) fail("grid count " + std::to_string(count) + " is negative");
    std::vector<Descriptor> grids;
    for (std::int32_t i = 0; i < count; ++i) grids.push_back(grid(i));
    check_instances(grids);
    if (pos_ != size_) {
      field_ = pos_;
      where_.clear();
      fail(bytes(size_ - pos_) + (size_ - pos_ == 1 ? " follows" : " follow") + " the last grid");
    }
  }

 private:
  [[noreturn]] void fail(const std::string& problem) const {
    std::string node;
    if (node_kind_) node = std::string(node_kind_) + " at " + str(node_origin_) + " ";
    throw InputError(path_.string(), "not a readable .vdb file: " + where_ + node + problem +
                                         " (byte " + std::to_string(field_) + ")");
  }

  std::size_t left() const { return end_ - pos_; }

  // The next n bytes, for a part whose size the file gave just before (errors point there).
  const std::uint8_t* claim(std::uint64_t n, const char* what) {
    if (n > left()) {
      fail(std::string(what) + " of " + bytes(n) + " exceeds the " + bytes(left()) + " left");
    }
    const std::uint8_t* p = data_ + pos_;
    pos_ += static_cast<std::size_t>(n);
    return p;
  }
  // The next n bytes, for a part of a fixed size (errors point at it).
  const std::uint8_t* take(std::uint64_t n, const char* what) {
    field_ = pos_;
    return claim(n, what);
  }
  template <typename T>
  T get(const char* what) {
    T value;
    std::memcpy(&value, take(sizeof(T), what), sizeof(T));
    return value;
  }
  // openvdb::readString: a 32-bit length, then the characters.
  std::string get_string(const char* what) {
    const auto n = get<std::uint32_t>((std::string(what) + " length").c_str());
    return std::string(reinterpret_cast<const char*>(claim(n, what)), n);
  }
  openvdb::Coord get_coord(const char* what) {
    std::int32_t xyz[3];
    std::memcpy(xyz, take(kCoordBytes, what), kCoordBytes);
    return openvdb::Coord(xyz);
  }
  std::uint8_t* scratch(std::size_t n) {
    if (scratch_.size() < n + 1) scratch_.resize(n + 1);
    return scratch_.data();
  }

  // ---- file header (Archive::readHeader) -----------------------------------------------------
  void header() {
    std::int64_t magic = 0;
    if (size_ >= sizeof(magic)) std::memcpy(&magic, data_, sizeof(magic));
    if (magic != openvdb::OPENVDB_MAGIC) fail("no OpenVDB magic number at its start");
    pos_ = sizeof(magic);
    const auto version = get<std::uint32_t>("file format version");
    if (version < openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION ||
        version > openvdb::OPENVDB_FILE_VERSION) {
      fail("file format version " + std::to_string(version) + " is not one of " +
           std::to_string(openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION) + " to " +
           std::to_string(openvdb::OPENVDB_FILE_VERSION) + ", those OpenVDB 10 reads and writes");
    }
    take(2 * sizeof(std::uint32_t), "library version");  // informative only
    const auto offsets = get<std::uint8_t>("grid offsets flag");
    if (offsets > 1) fail("grid offsets flag " + std::to_string(offsets) + " is neither 0 nor 1");
    has_offsets_ = offsets == 1;
    constexpr std::size_t kUuidBytes = 36;
    const std::uint8_t* uuid = take(kUuidBytes, "UUID");
    for (std::size_t i = 0; i < kUuidBytes; ++i) {
      const bool hyphen = i == 8 || i == 13 || i == 18 || i == 23;
      if (hyphen ? uuid[i] != '-' : !std::isxdigit(uuid[i]))
        fail("UUID is not 8-4-4-4-12 hex digits");
    }
  }

  // ---- metadata (MetaMap::readMeta, Metadata::read) -----------------------------------------
  // Returns the map's is_saved_as_half_float flag (false when absent).
  bool meta_map() {
    const std::string owner = where_;
    bool half_meta = false;
    const auto count = get<std::uint32_t>("metadata count");
    for (std::uint32_t i = 0; i < count; ++i) {
      where_ = owner;
      const std::string name = get_string("metadata name");
      where_ = owner + "metadata '" + shown(name) + "' ";
      const std::string type = get_string("type name");
      const auto size = get<std::uint32_t>("size");
      // GridBase::saveFloatAsHalf(): this entry (the last of its name) sets the value size a
      // grid's nodes are read at, the type name's suffix that of its delayed loads.
      const bool half_flag = name == openvdb::GridBase::META_SAVE_HALF_FLOAT;
      if (half_flag && type != openvdb::BoolMetadata::staticTypeName())
        fail("has type '" + shown(type) + "', not the bool OpenVDB writes");
      if (type == openvdb::io::DelayedLoadMetadata::staticTypeName()) {
        claim(size, "value");
        const std::size_t outer_end = end_;
        end_ = pos_;
        pos_ -= size;
        delayed_load(size);
        end_ = outer_end;
        continue;
      }
      const std::uint8_t* value = claim(size, "value");
      if (type == openvdb::StringMetadata::staticTypeName()) continue;
      bool known = false;
      for (const auto& [fixed_type, fixed_bytes] : fixed_metadata()) {
        if (type != fixed_type) continue;
        known = true;
        if (size != fixed_bytes) {
          fail("of type " + type + " has " + bytes(size) + ", not " + std::to_string(fixed_bytes));
        }
        if (type == openvdb::BoolMetadata::staticTypeName() && value[0] > 1)
          fail("is a bool of byte " + std::to_string(value[0]));
        break;
      }
      // Types OpenVDB does not know it keeps as raw bytes (UnknownMetadata), bounded above.
      if (!known && openvdb::Metadata::isRegisteredType(type))
        fail("has type '" + shown(type) + "', whose layout this check does not know");
      if (half_flag) half_meta = value[0] == 1;
    }
    where_ = owner;
    return half_meta;
  }

  // io::DelayedLoadMetadata::readValue: a leaf count, then a mask byte and a chunk size per
  // leaf, each array raw or blosc-compressed (padded to 128 bytes when shorter).
  void delayed_load(std::uint32_t size) {
    if (size == 0) return;
    const auto count = get<std::uint32_t>("leaf count");
    if (count > size_ / kMaskBytes<LeafNode>) {
      fail("counts " + count_of(count, "leaf", "leaves") + ", more than a file of " + bytes(size_) +
           " holds");
    }
    const auto mask_bytes = get<std::uint32_t>("mask size");
    if (mask_bytes > 0) {
      blosc_array(mask_bytes, count * sizeof(openvdb::io::DelayedLoadMetadata::MaskType));
    } else {
      claim(count * sizeof(openvdb::io::DelayedLoadMetadata::MaskType), "mask");
    }
    const auto sizes_bytes = get<std::uint32_t>("chunk size array size");
    const std::uint64_t sizes =
        std::uint64_t(count) * sizeof(openvdb::io::DelayedLoadMetadata::CompressedSizeType);
    if (sizes_bytes == std::numeric_limits<std::uint32_t>::max()) {
      // no chunk sizes stored
    } else if (sizes_bytes > 0) {
      blosc_array(sizes_bytes, sizes);
    } else {
      claim(sizes, "chunk size array");
    }
    if (pos_ != end_) {
      field_ = pos_;
      fail("holds " + bytes(end_ - pos_) + " after its arrays");
    }
  }

  void blosc_array(std::uint32_t size, std::uint64_t expected) {
    const std::uint8_t* src = claim(size, "blosc array");
    std::size_t nbytes = 0;
    if (size < BLOSC_MIN_HEADER_LENGTH || blosc_cbuffer_validate(src, size, &nbytes) != 0)
      fail("blosc array of " + bytes(size) + " has no valid blosc header");
    const bool padded = nbytes == std::size_t(openvdb::compression::BLOSC_PAD_BYTES) &&
                        expected <= std::uint64_t(openvdb::compression::BLOSC_PAD_BYTES);
    if (nbytes == 0 || (nbytes != expected && !padded)) {
      fail("blosc array holds " + bytes(nbytes) + ", not " + std::to_string(expected));
    }
    if (blosc_decompress_ctx(src, scratch(nbytes), nbytes, 1) != static_cast<int>(nbytes))
      fail("blosc array of " + bytes(size) + " does not decompress");
  }

  // ---- grids (GridDescriptor::read, Archive::readGrid) ---------------------------------------
  Descriptor grid(std::int32_t index) {
    where_ = "grid " + std::to_string(index) + " ";
    Descriptor d;
    d.name = get_string("name");
    d.shown_name = shown(openvdb::io::GridDescriptor::nameAsString(d.name));
    where_ = "grid '" + d.shown_name + "' ";
    d.type = get_string("type name");
    const std::size_t type_at = field_;
    const std::string half_suffix = "_HalfFloat";
    const bool half =
        d.type.size() > half_suffix.size() &&
        d.type.compare(d.type.size() - half_suffix.size(), half_suffix.size(), half_suffix) == 0;
    if (half) d.type.resize(d.type.size() - half_suffix.size());
    ValueLayout layout;
    if (!match_tree<openvdb::FloatTree>(d.type, half, layout) &&
        !match_tree<openvdb::Int32Tree>(d.type, half, layout) &&
        !match_tree<openvdb::Vec3STree>(d.type, half, layout)) {
      fail("has type '" + shown(d.type) + "', not a tree a map holds (" +
           openvdb::FloatTree::treeType() + ", " + openvdb::Int32Tree::treeType() + " or " +
           openvdb::Vec3STree::treeType() + ")");
    }
    d.parent = get_string("instance parent name");
    d.parent_at = field_;
    const bool instance = !d.parent.empty();
    std::int64_t positions[3];  // grid, blocks (topology end), end
    std::size_t position_at[3];
    for (int i = 0; i < 3; ++i) {
      positions[i] = get<std::int64_t>("stream position");
      position_at[i] = field_;
    }
    const auto check_position = [&](int i, std::uint64_t actual, const char* what) {
      if (!has_offsets_ || positions[i] == static_cast<std::int64_t>(actual)) return;
      field_ = position_at[i];
      fail("descriptor puts its " + std::string(what) + " at byte " + std::to_string(positions[i]) +
           ", not " + std::to_string(actual));
    };
    check_position(0, pos_, "start");

    compression_ = get<std::uint32_t>("compression flags");
    constexpr std::uint32_t kKnown =
        openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK | openvdb::io::COMPRESS_BLOSC;
    if (compression_ & ~kKnown)
      fail("compression flags " + std::to_string(compression_) + " hold unknown bits");
    const bool half_meta = meta_map();
    if (half_meta != half) {
      field_ = type_at;
      fail(std::string("metadata '") + openvdb::GridBase::META_SAVE_HALF_FLOAT + "' says " +
           (half_meta ? "half" : "full") + " floats, its type name " + (half ? "half" : "full") +
           ": OpenVDB would read its nodes at a size they were not written at");
    }
    transform();
    if (!instance) {
      topology(layout);
      check_position(1, pos_, "buffers");
      buffers(layout);
    } else {
      check_position(1, 0, "buffers");  // an instance has no tree of its own
    }
    check_position(2, pos_, "end");
    return d;
  }

  // Transform::read: a registered map type name, then that map's values.
  void transform() {
    const std::string type = get_string("transform type name");
    std::size_t value_bytes = 0;
    for (const auto& [map_type, map_bytes] : linear_maps())
      if (type == map_type) value_bytes = map_bytes;
    if (value_bytes == 0)
      fail("transform '" + shown(type) + "' is not a linear map OpenVDB writes");
    const std::uint8_t* values = take(value_bytes, "transform");
    for (std::size_t i = 0; i < value_bytes; i += sizeof(double)) {
      double v;
      std::memcpy(&v, values + i, sizeof(v));
      if (!std::isfinite(v)) fail("transform " + type + " holds a value that is not finite");
    }
    // Reading an affine map inverts it: let OpenVDB try, on these bytes only.
    try {
      std::istringstream in(std::string(reinterpret_cast<const char*>(values), value_bytes));
      openvdb::math::MapRegistry::createMap(type)->read(in);
    } catch (const openvdb::Exception& e) {
      fail("transform " + type + ": " + e.what());
    }
  }

  // ---- tree topology (TreeBase, RootNode, InternalNode, LeafNode ::readTopology) -----------
  void topology(const ValueLayout& layout) {
    const auto buffer_count = get<std::int32_t>("buffer count");
    if (buffer_count != 1) fail("tree has " + std::to_string(buffer_count) + " buffers, not 1");
    take(layout.value_bytes, "background");
    const auto tiles = get<std::uint32_t>("root tile count");
    const std::size_t tiles_at = field_;
    const auto children = get<std::uint32_t>("root child count");
    const std::size_t children_at = field_;
    if (tiles == 0 && children == 0) return;

    const std::uint64_t tile_bytes = kCoordBytes + layout.value_bytes + 1;
    if (tiles * tile_bytes > left()) {
      field_ = tiles_at;
      fail("root holds " + count_of(tiles, "tile", "tiles") + " of " + bytes(tile_bytes) +
           ", more than the " + bytes(left()) + " left");
    }
    for (std::uint32_t i = 0; i < tiles; ++i) {
      root_key(get_coord("root tile origin"), "root tile", i == 0);
      take(layout.value_bytes, "root tile value");
      const auto active = get<std::uint8_t>("root tile state");
      if (active > 1) fail("root tile state " + std::to_string(active) + " is neither 0 nor 1");
    }
    const std::uint64_t child_bytes = kCoordBytes + min_bytes<UpperNode>();
    if (children * child_bytes > left()) {
      field_ = children_at;
      fail("root holds " + count_of(children, "child", "children") + " of at least " +
           bytes(child_bytes) + ", more than the " + bytes(left()) + " left");
    }
    for (std::uint32_t i = 0; i < children; ++i) {
      const openvdb::Coord origin = get_coord("root child origin");
      root_key(origin, "root child", i == 0);
      internal<UpperNode>(origin, layout);
    }
    node_kind_ = nullptr;
  }

  // Root entries are keyed by origin in a std::map: OpenVDB writes them in its order, aligned
  // to the child node's size. (A repeated child would leak the first; buffers are read in key
  // order.)
  void root_key(const openvdb::Coord& origin, const char* what, bool first) {
    if ((origin.x() | origin.y() | origin.z()) & static_cast<std::int32_t>(UpperNode::DIM - 1)) {
      fail(std::string(what) + " origin " + str(origin) + " is not a multiple of " +
           std::to_string(UpperNode::DIM));
    }
    if (!first && !(previous_key_ < origin)) {
      fail(std::string(what) + " origin " + str(origin) + " does not follow " + str(previous_key_) +
           " in order");
    }
    previous_key_ = origin;
  }

  // The least bytes a node's topology takes: its masks (and an internal node's value array flag).
  template <typename NodeT>
  static constexpr std::uint64_t min_bytes() {
    if constexpr (std::is_same_v<NodeT, LeafNode>) {
      return kMaskBytes<LeafNode>;
    } else {
      return 2 * kMaskBytes<NodeT> + 1;
    }
  }

  template <typename NodeT>
  void internal(const openvdb::Coord& origin, const ValueLayout& layout) {
    using ChildT = typename NodeT::ChildNodeType;
    constexpr std::size_t kBytes = kMaskBytes<NodeT>;
    node_kind_ = std::is_same_v<NodeT, UpperNode> ? "upper node" : "lower node";
    node_origin_ = origin;
    const std::uint8_t* child_mask = take(kBytes, "child mask");
    const std::uint8_t* value_mask = take(kBytes, "value mask");
    for (std::size_t i = 0; i < kBytes; ++i) {
      if (child_mask[i] & value_mask[i]) {
        field_ = pos_ - kBytes + i;
        fail("has a child and an active tile at one place");
      }
    }
    values(NodeT::NUM_VALUES, value_mask, kBytes, layout);
    const std::uint64_t children = count_on(child_mask, kBytes);
    if (children * min_bytes<ChildT>() > left()) {
      field_ = static_cast<std::size_t>(child_mask - data_);
      fail("has " + count_of(children, "child", "children") + " of at least " +
           bytes(min_bytes<ChildT>()) + ", more than the " + bytes(left()) + " left");
    }
    for (std::size_t w = 0; w < kBytes; w += sizeof(std::uint64_t)) {
      std::uint64_t word;
      std::memcpy(&word, child_mask + w, sizeof(word));
      for (; word != 0; word &= word - 1) {
        const openvdb::Index n = static_cast<openvdb::Index>(w * 8 + __builtin_ctzll(word));
        openvdb::Coord local;
        NodeT::offsetToLocalCoord(n, local);
        const openvdb::Coord child_origin = origin + (local << ChildT::TOTAL);
        if constexpr (std::is_same_v<ChildT, LeafNode>) {
          leaves_.push_back({pos_, child_origin});
          node_kind_ = "leaf";
          node_origin_ = child_origin;
          take(kMaskBytes<LeafNode>, "value mask");
        } else {
          internal<ChildT>(child_origin, layout);
        }
      }
    }
  }

  // ---- tree buffers (RootNode, InternalNode, LeafNode ::readBuffers) ------------------------
  // Leaves in topology order (the root's children in key order, then the child masks' order).
  // io::File streams are seekable, so a leaf skips its stored value mask and reads its values
  // against the mask its topology gave.
  void buffers(const ValueLayout& layout) {
    for (const LeafAt& leaf : leaves_) {
      node_kind_ = "leaf";
      node_origin_ = leaf.origin;
      take(kMaskBytes<LeafNode>, "buffer value mask");
      values(LeafNode::SIZE, data_ + leaf.mask_at, kMaskBytes<LeafNode>, layout);
    }
    leaves_.clear();
    node_kind_ = nullptr;
  }

  // io::readCompressedValues: a flag byte, up to two inactive values and a selection mask,
  // then the values (only the active ones under mask compression), raw or in one chunk.
  void values(std::size_t count, const std::uint8_t* mask, std::size_t mask_bytes,
              const ValueLayout& layout) {
    using namespace openvdb::io;
    const auto flag = get<std::uint8_t>("value array flag");
    if (flag > NO_MASK_AND_ALL_VALS) {
      fail("value array flag " + std::to_string(flag) + " is not one OpenVDB writes (0 to " +
           std::to_string(NO_MASK_AND_ALL_VALS) + ")");
    }
    if (flag == NO_MASK_AND_ONE_INACTIVE_VAL || flag == MASK_AND_ONE_INACTIVE_VAL ||
        flag == MASK_AND_TWO_INACTIVE_VALS) {
      take(layout.value_bytes, "inactive value");
    }
    if (flag == MASK_AND_TWO_INACTIVE_VALS) take(layout.value_bytes, "second inactive value");
    if (flag == MASK_AND_NO_INACTIVE_VALS || flag == MASK_AND_ONE_INACTIVE_VAL ||
        flag == MASK_AND_TWO_INACTIVE_VALS) {
      take(mask_bytes, "selection mask");
    }
    const bool active_only = (compression_ & COMPRESS_ACTIVE_MASK) && flag != NO_MASK_AND_ALL_VALS;
    const std::size_t n = active_only ? count_on(mask, mask_bytes) : count;
    if (layout.half && n == 0) return;
    const std::size_t array_bytes = n * layout.stored_bytes;
    if (compression_ & COMPRESS_BLOSC) {
      chunk(array_bytes, true);
    } else if (compression_ & COMPRESS_ZIP) {
      chunk(array_bytes, false);
    } else {
      take(array_bytes, "value array");
    }
  }

  // io::bloscFromStream / unzipFromStream: a 64-bit size, negative for raw bytes; then the bytes.
  // A chunk must decompress to exactly the expected bytes, so OpenVDB never throws midway.
  void chunk(std::size_t expected, bool blosc) {
    const auto stored = get<std::int64_t>("chunk size");
    if (stored <= 0) {
      const std::uint64_t raw = 0 - static_cast<std::uint64_t>(stored);
      if (raw != expected) {
        fail("raw chunk of " + bytes(raw) + " where " + std::to_string(expected) + " are expected");
      }
      claim(raw, "raw chunk");
      return;
    }
    const std::uint8_t* src = claim(static_cast<std::uint64_t>(stored), "compressed chunk");
    const auto size = static_cast<std::size_t>(stored);
    if (blosc) {
      // OpenVDB hands blosc the chunk without its size: the header's must fit in it.
      std::size_t nbytes = 0;
      if (size < BLOSC_MIN_HEADER_LENGTH || blosc_cbuffer_validate(src, size, &nbytes) != 0)
        fail("blosc chunk of " + bytes(size) + " has no valid blosc header");
      if (nbytes != expected) {
        fail("blosc chunk holds " + bytes(nbytes) + " where " + std::to_string(expected) +
             " are expected");
      }
      if (blosc_decompress_ctx(src, scratch(expected), expected, 1) != static_cast<int>(expected)) {
        fail("blosc chunk of " + bytes(size) + " does not decompress");
      }
    } else {
      uLongf out = expected;
      if (uncompress(scratch(expected), &out, src, static_cast<uLong>(size)) != Z_OK ||
          out != expected) {
        fail("zip chunk of " + bytes(size) + " does not inflate to the " + bytes(expected) +
             " expected");
      }
    }
  }

  // Archive::connectInstance: an instance takes the tree of a grid of its type.
  void check_instances(const std::vector<Descriptor>& grids) {
    std::unordered_map<std::string, const Descriptor*> by_name;
    for (const Descriptor& d : grids)
      if (d.parent.empty()) by_name.emplace(d.name, &d);
    for (const Descriptor& d : grids) {
      if (d.parent.empty()) continue;
      const auto it = by_name.find(d.parent);
      if (it == by_name.end() || it->second->type != d.type) {
        where_ = "grid '" + d.shown_name + "' ";
        field_ = d.parent_at;
        fail("is an instance of '" + shown(openvdb::io::GridDescriptor::nameAsString(d.parent)) +
             "', which the file does not hold as a grid of its type");
      }
    }
  }

  struct LeafAt {
    std::size_t mask_at;  // offset of the leaf's topology value mask
    openvdb::Coord origin;
  };

  const fs::path& path_;
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t end_;  // of the part being read: the file, or one metadata value
  std::size_t pos_ = 0;
  std::size_t field_ = 0;  // start of the field an error is about
  std::string where_;      // "grid 'tsdf' ", "file metadata 'x' ", ...
  const char* node_kind_ = nullptr;
  openvdb::Coord node_origin_;
  bool has_offsets_ = false;
  std::uint32_t compression_ = 0;
  openvdb::Coord previous_key_;
  std::vector<LeafAt> leaves_;
  std::vector<std::uint8_t> scratch_;
};
}  // namespace

void check_vdb_file(const fs::path& path) {
  openvdb::initialize();  // the metadata and map registries
  const MappedFile file(path);
  Walker(path, file.data(), file.size()).walk();
}

}  // namespace pvdb

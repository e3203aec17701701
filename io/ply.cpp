#include "io/ply.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <ostream>
#include <sstream>

#include "io/atomic_file.h"
#include "io/error.h"

namespace pvdb {

namespace {
template <typename T>
void put(std::string& buffer, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  buffer.append(bytes, sizeof(T));
}

// ---- reading -------------------------------------------------------------------------------

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };
enum class PlyFormat { kAscii, kBinaryLittle, kBinaryBig };

bool parse_type(const std::string& s, PlyType& type) {
  static const std::pair<const char*, PlyType> names[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [name, t] : names) {
    if (s == name) {
      type = t;
      return true;
    }
  }
  return false;
}

std::size_t size_of(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;  // lists only
  PlyType type = PlyType::kFloat32;      // the scalar's or the list items' type
};

struct PlyElement {
  std::string name;
  std::size_t count = 0;
  std::vector<PlyProperty> properties;
};

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  std::size_t data_start = 0;  // byte offset of the first data byte
};

PlyHeader parse_header(const std::string& file, const std::string& where) {
  PlyHeader header;
  std::size_t pos = 0;
  bool have_format = false;
  for (int line_number = 1;; ++line_number) {
    const std::size_t eol = file.find('\n', pos);
    if (eol == std::string::npos) throw InputError(where, "PLY header has no end_header line");
    std::string line = file.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    const std::string at = "PLY header line " + std::to_string(line_number) + ": ";
    if (line_number == 1) {
      if (keyword != "ply") throw InputError(where, "not a PLY file (no 'ply' magic line)");
      continue;
    }
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") {
      if (!have_format) throw InputError(where, "PLY header has no format line");
      header.data_start = pos;
      return header;
    }
    if (keyword == "format") {
      std::string format, version;
      words >> format >> version;
      if (format == "ascii") {
        header.format = PlyFormat::kAscii;
      } else if (format == "binary_little_endian") {
        header.format = PlyFormat::kBinaryLittle;
      } else if (format == "binary_big_endian") {
        header.format = PlyFormat::kBinaryBig;
      } else {
        throw InputError(where, at + "unknown format '" + format + "'");
      }
      have_format = true;
    } else if (keyword == "element") {
      PlyElement element;
      long long count = -1;
      words >> element.name >> count;
      if (element.name.empty() || !words || count < 0) {
        throw InputError(where, at + "expected 'element NAME COUNT'");
      }
      element.count = static_cast<std::size_t>(count);
      for (const PlyElement& e : header.elements) {
        if (e.name == element.name)
          throw InputError(where, at + "element '" + e.name + "' repeated");
      }
      header.elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (header.elements.empty()) throw InputError(where, at + "property before any element");
      PlyProperty property;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type >> property.name;
        property.is_list = true;
        if (!parse_type(count_type, property.count_type) || !parse_type(item_type, property.type) ||
            property.name.empty() || property.count_type == PlyType::kFloat32 ||
            property.count_type == PlyType::kFloat64) {
          throw InputError(where, at + "expected 'property list COUNT_TYPE ITEM_TYPE NAME' with "
                                       "an integer count type");
        }
      } else {
        words >> property.name;
        if (!parse_type(type, property.type) || property.name.empty()) {
          throw InputError(
              where, at + "expected 'property TYPE NAME' with a known type, got '" + line + "'");
        }
      }
      for (const PlyProperty& q : header.elements.back().properties) {
        if (q.name == property.name)
          throw InputError(where, at + "property '" + q.name + "' repeated");
      }
      header.elements.back().properties.push_back(std::move(property));
    } else {
      throw InputError(where, at + "unknown keyword '" + keyword + "'");
    }
  }
}

// Reads binary scalars; returns false at the end of the data.
class BinaryValues {
 public:
  BinaryValues(const char* begin, const char* end, bool swap) : p_(begin), end_(end), swap_(swap) {}

  bool next(PlyType type, double& value) {
    const std::size_t n = size_of(type);
    if (static_cast<std::size_t>(end_ - p_) < n) return false;
    char bytes[8];
    std::memcpy(bytes, p_, n);
    p_ += n;
    if (swap_) std::reverse(bytes, bytes + n);
    switch (type) {
      case PlyType::kInt8:
        value = get<std::int8_t>(bytes);
        break;
      case PlyType::kUint8:
        value = get<std::uint8_t>(bytes);
        break;
      case PlyType::kInt16:
        value = get<std::int16_t>(bytes);
        break;
      case PlyType::kUint16:
        value = get<std::uint16_t>(bytes);
        break;
      case PlyType::kInt32:
        value = get<std::int32_t>(bytes);
        break;
      case PlyType::kUint32:
        value = get<std::uint32_t>(bytes);
        break;
      case PlyType::kFloat32:
        value = get<float>(bytes);
        break;
      case PlyType::kFloat64:
        value = get<double>(bytes);
        break;
    }
    return true;
  }
  const char* problem() const { return "truncated binary data"; }
  std::size_t remaining() const { return static_cast<std::size_t>(end_ - p_); }
  // Fewest bytes a row of these properties takes.
  static std::size_t min_row_bytes(const std::vector<PlyProperty>& properties) {
    std::size_t n = 0;
    for (const PlyProperty& p : properties) n += size_of(p.is_list ? p.count_type : p.type);
    return n;
  }

 private:
  template <typename T>
  static T get(const char* bytes) {
    T v;
    std::memcpy(&v, bytes, sizeof(T));
    return v;
  }
  const char* p_;
  const char* end_;
  bool swap_;
};

// Reads whitespace-separated ascii numbers; returns false at the end or on a non-number.
class AsciiValues {
 public:
  AsciiValues(const char* begin, const char* end) : p_(begin), end_(end) {}

  bool next(PlyType, double& value) {
    while (p_ < end_ && std::isspace(static_cast<unsigned char>(*p_))) ++p_;
    if (p_ == end_) {
      problem_ = "truncated ascii data";
      return false;
    }
    const char* start = p_ + (*p_ == '+' ? 1 : 0);
    const auto [ptr, ec] = std::from_chars(start, end_, value);
    if (ec != std::errc() || (ptr < end_ && !std::isspace(static_cast<unsigned char>(*ptr)))) {
      problem_ = "non-numeric ascii value";
      return false;
    }
    p_ = ptr;
    return true;
  }
  const char* problem() const { return problem_; }
  std::size_t remaining() const { return static_cast<std::size_t>(end_ - p_); }
  // Fewest bytes a row of these properties takes: one character per value.
  static std::size_t min_row_bytes(const std::vector<PlyProperty>& properties) {
    return properties.size();
  }

 private:
  const char* p_;
  const char* end_;
  const char* problem_ = "";
};

bool is_face_list(const PlyProperty& p) {
  return p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index");
}

template <typename Values>
void read_body(Values& values, const PlyHeader& header, const std::string& where,
               const std::function<bool(const std::string&)>& keep, PlyData& data) {
  for (const PlyElement& element : header.elements) {
    const bool is_vertex = element.name == "vertex";
    const bool is_face = element.name == "face";
    // Rows without properties hold nothing to read. Columns grow as rows are read, so a count
    // larger than the data can hold ends in a truncation error, not in a huge allocation.
    const std::size_t row_bytes = Values::min_row_bytes(element.properties);
    if (row_bytes == 0) continue;
    const std::size_t rows_that_fit = std::min(element.count, values.remaining() / row_bytes);
    std::vector<std::vector<double>*> columns(element.properties.size(), nullptr);
    if (is_vertex) {
      for (std::size_t k = 0; k < element.properties.size(); ++k) {
        const PlyProperty& p = element.properties[k];
        if (p.is_list || !keep(p.name)) continue;
        columns[k] = &data.vertex_properties[p.name];
        columns[k]->reserve(rows_that_fit);
      }
    }
    std::vector<double> polygon;
    for (std::size_t row = 0; row < element.count; ++row) {
      for (std::size_t k = 0; k < element.properties.size(); ++k) {
        const PlyProperty& p = element.properties[k];
        const auto fail = [&]() {
          throw InputError(where, std::string(values.problem()) + " in element '" + element.name +
                                      "' row " + std::to_string(row) + " of " +
                                      std::to_string(element.count) + ", property '" + p.name +
                                      "'");
        };
        double value = 0;
        if (!p.is_list) {
          if (!values.next(p.type, value)) fail();
          if (columns[k]) columns[k]->push_back(value);
          continue;
        }
        if (!values.next(p.count_type, value)) fail();
        // Each entry takes at least one byte, so a length beyond the remaining data is bad.
        if (!(value >= 0 && value <= static_cast<double>(values.remaining())) ||
            value != std::floor(value)) {
          throw InputError(where, "bad list length in element '" + element.name + "' row " +
                                      std::to_string(row));
        }
        const auto length = static_cast<std::size_t>(value);
        const bool keep_polygon = is_face && is_face_list(p);
        polygon.clear();
        for (std::size_t i = 0; i < length; ++i) {
          if (!values.next(p.type, value)) fail();
          if (keep_polygon) polygon.push_back(value);
        }
        for (double index : polygon) {
          if (!(index >= 0 && index < static_cast<double>(data.vertex_count)) ||
              index != std::floor(index)) {
            std::ostringstream shown;
            shown << index;
            throw InputError(where, "face " + std::to_string(row) + " has vertex index " +
                                        shown.str() + " outside 0.." +
                                        std::to_string(data.vertex_count));
          }
        }
        for (std::size_t i = 2; i < polygon.size(); ++i) {
          data.triangles.push_back({static_cast<std::int32_t>(polygon[0]),
                                    static_cast<std::int32_t>(polygon[i - 1]),
                                    static_cast<std::int32_t>(polygon[i])});
        }
      }
    }
  }
}

PlyData parse_ply(const std::filesystem::path& path,
                  const std::function<bool(const std::string&)>& keep) {
  const std::string where = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(where, "cannot open PLY file");
  const std::string file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const PlyHeader header = parse_header(file, where);
  PlyData data;
  for (const PlyElement& element : header.elements) {
    if (element.name != "vertex") continue;
    data.vertex_count = element.count;
    for (const PlyProperty& p : element.properties) {
      if (!p.is_list) data.vertex_property_names.push_back(p.name);
    }
  }
  const char* begin = file.data() + header.data_start;
  const char* end = file.data() + file.size();
  if (header.format == PlyFormat::kAscii) {
    AsciiValues values(begin, end);
    read_body(values, header, where, keep, data);
  } else {
    BinaryValues values(begin, end, header.format == PlyFormat::kBinaryBig);
    read_body(values, header, where, keep, data);
  }
  return data;
}
}  // namespace

const std::vector<double>* PlyData::find(const std::string& name) const {
  const auto it = vertex_properties.find(name);
  return it == vertex_properties.end() ? nullptr : &it->second;
}

PlyData read_ply_data(const std::filesystem::path& path) {
  return parse_ply(path, [](const std::string&) { return true; });
}

Mesh read_ply(const std::filesystem::path& path) {
  static const char* const wanted[] = {"x", "y", "z", "red", "green", "blue", "instance", "label"};
  const PlyData data = parse_ply(path, [](const std::string& name) {
    return std::find(std::begin(wanted), std::end(wanted), name) != std::end(wanted);
  });
  const auto *x = data.find("x"), *y = data.find("y"), *z = data.find("z");
  if (!x || !y || !z) throw InputError(path.string(), "PLY has no vertex properties x y z");
  Mesh mesh;
  const std::size_t n = data.vertex_count;
  mesh.vertices.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    mesh.vertices[i] = Eigen::Vector3f(static_cast<float>((*x)[i]), static_cast<float>((*y)[i]),
                                       static_cast<float>((*z)[i]));
  }
  const auto *r = data.find("red"), *g = data.find("green"), *b = data.find("blue");
  if (r && g && b) {
    const auto channel = [](double v) {  // clamped to 0..255; NaN reads as 0
      return static_cast<std::uint8_t>(v > 0 ? std::min(v, 255.0) : 0.0);
    };
    mesh.colors.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      mesh.colors[i] = {channel((*r)[i]), channel((*g)[i]), channel((*b)[i])};
    }
  }
  const auto to_int = [&](const std::string& name, const std::vector<double>& column) {
    std::vector<std::int32_t> out(column.size());
    for (std::size_t i = 0; i < column.size(); ++i) {
      // Truncated toward zero, as the integer PLY types it normally comes from are exact.
      if (!(column[i] > std::numeric_limits<std::int32_t>::min() - 1.0 &&
            column[i] < std::numeric_limits<std::int32_t>::max() + 1.0)) {
        std::ostringstream shown;
        shown << column[i];
        throw InputError(path.string(), "vertex " + std::to_string(i) + " has " + name + " " +
                                            shown.str() + ", not a 32-bit integer");
      }
      out[i] = static_cast<std::int32_t>(column[i]);
    }
    return out;
  };
  if (const auto* instance = data.find("instance")) mesh.instances = to_int("instance", *instance);
  if (const auto* label = data.find("label")) mesh.labels = to_int("label", *label);
  mesh.faces = data.triangles;
  return mesh;
}

void write_ply(const std::filesystem::path& path, const Mesh& mesh) {
  const std::size_t n = mesh.vertices.size();
  if ((!mesh.colors.empty() && mesh.colors.size() != n) ||
      (!mesh.instances.empty() && mesh.instances.size() != n) ||
      (!mesh.labels.empty() && mesh.labels.size() != n)) {
    throw InputError(path.string(), "mesh attribute columns differ in length from the vertices");
  }
  std::string header =
      "ply\nformat binary_little_endian 1.0\ncomment PanopticVDB mesh\nelement vertex " +
      std::to_string(n) +
      "\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property int instance\nproperty int label\nelement face " +
      std::to_string(mesh.faces.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  std::string body;
  body.reserve(n * 23 + mesh.faces.size() * 13);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& v = mesh.vertices[i];
    put(body, v.x());
    put(body, v.y());
    put(body, v.z());
    const std::array<std::uint8_t, 3> c =
        mesh.colors.empty() ? std::array<std::uint8_t, 3>{0, 0, 0} : mesh.colors[i];
    body.append(reinterpret_cast<const char*>(c.data()), 3);
    put(body, mesh.instances.empty() ? std::int32_t{0} : mesh.instances[i]);
    put(body, mesh.labels.empty() ? std::int32_t{0} : mesh.labels[i]);
  }
  for (const auto& f : mesh.faces) {
    put(body, std::uint8_t{3});
    put(body, f[0]);
    put(body, f[1]);
    put(body, f[2]);
  }
  write_atomically(path, [&](std::ostream& out) {
    out.write(header.data(), static_cast<std::streamsize>(header.size()));
    out.write(body.data(), static_cast<std::streamsize>(body.size()));
  });
}

}  // namespace pvdb

#include "simulation/scannet_export.h"

#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "io/atomic_file.h"
#include "io/error.h"
#include "io/image.h"

namespace pvdb::sim {

namespace fs = std::filesystem;

namespace {
// `encode` returns the file's bytes; its failure becomes an InputError naming the file.
template <class Encode>
void write_encoded(const fs::path& path, Encode encode) {
  std::vector<unsigned char> bytes;
  try {
    bytes = encode();
  } catch (const std::exception& e) {
    throw InputError(path.string(), std::string("cannot encode image (") + e.what() + ")");
  }
  write_atomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
  });
}

void write_json(const fs::path& path, const nlohmann::json& j) {
  write_text_atomically(path, j.dump() + "\n");
}
}  // namespace

void write_png(const fs::path& path, const cv::Mat& image) {
  write_encoded(path, [&] { return encode_png(image); });
}

void write_jpg(const fs::path& path, const cv::Mat& rgb) {
  write_encoded(path, [&] { return encode_jpeg(rgb, 95); });
}

void write_matrix(const fs::path& path, const Eigen::Matrix4d& m) {
  std::string text;
  char buffer[64];
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buffer, sizeof buffer, c ? " %.9g" : "%.9g", m(r, c) == 0 ? 0.0 : m(r, c));
      text += buffer;
    }
    text += "\n";
  }
  write_text_atomically(path, text);
}

void write_panoptic(const fs::path& png, const fs::path& json, const PanopticImage& panoptic) {
  cv::Mat rgb(panoptic.ids.rows, panoptic.ids.cols, CV_8UC3);
  for (int v = 0; v < rgb.rows; ++v) {
    const std::int32_t* in = panoptic.ids.ptr<std::int32_t>(v);
    cv::Vec3b* out = rgb.ptr<cv::Vec3b>(v);
    for (int u = 0; u < rgb.cols; ++u) {
      const auto id = static_cast<std::uint32_t>(in[u]);
      out[u] = {static_cast<std::uint8_t>(id & 255), static_cast<std::uint8_t>((id >> 8) & 255),
                static_cast<std::uint8_t>((id >> 16) & 255)};
    }
  }
  write_png(png, rgb);
  nlohmann::json segments = nlohmann::json::array();
  for (const PanopticSegment& s : panoptic.segments) {
    segments.push_back({{"id", s.id},
                        {"category_id", s.category},
                        {"isthing", s.is_thing ? 1 : 0},
                        {"iscrowd", 0},
                        {"area", s.area}});
  }
  write_json(json, {{"segments_info", segments}});
}

void write_categories_json(const fs::path& path, const CategorySet& categories) {
  nlohmann::json list = nlohmann::json::array();
  for (const Category& c : categories.all()) {
    list.push_back({{"id", c.id}, {"name", c.name}, {"isthing", c.is_thing ? 1 : 0}});
  }
  write_json(path, {{"categories", list}});
}

void write_scannet_mesh(const fs::path& path, const std::vector<Eigen::Vector3f>& vertices,
                        const std::vector<Rgb>& colors,
                        const std::vector<std::array<std::int32_t, 3>>& faces) {
  if (colors.size() != vertices.size())
    throw InputError(path.string(), "one colour per vertex needed");
  const std::string header =
      "ply\nformat binary_little_endian 1.0\ncomment PanopticVDB simulate\nelement vertex " +
      std::to_string(vertices.size()) +
      "\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property uchar alpha\nelement face " +
      std::to_string(faces.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  std::string body(vertices.size() * 16 + faces.size() * 13, '\0');
  char* p = body.data();
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    std::memcpy(p, vertices[i].data(), 12);
    p[12] = static_cast<char>(colors[i][0]);
    p[13] = static_cast<char>(colors[i][1]);
    p[14] = static_cast<char>(colors[i][2]);
    p[15] = static_cast<char>(255);
    p += 16;
  }
  for (const auto& f : faces) {
    *p++ = 3;
    std::memcpy(p, f.data(), 12);
    p += 12;
  }
  write_atomically(path, [&](std::ostream& out) {
    out.write(header.data(), static_cast<std::streamsize>(header.size()));
    out.write(body.data(), static_cast<std::streamsize>(body.size()));
  });
}

void write_segments_json(const fs::path& path, const std::string& scene,
                         const std::vector<std::int32_t>& segment_of_vertex) {
  write_json(path, {{"params", {{"source", "panopticvdb simulate"}}},
                    {"sceneId", scene},
                    {"segIndices", segment_of_vertex}});
}

void write_aggregation_json(const fs::path& path, const std::string& scene,
                            const std::vector<SegGroup>& groups) {
  nlohmann::json list = nlohmann::json::array();
  for (const SegGroup& g : groups) {
    list.push_back({{"id", g.object_id},
                    {"objectId", g.object_id},
                    {"label", g.label},
                    {"segments", g.segments}});
  }
  write_json(path, {{"sceneId", scene}, {"appId", "panopticvdb.simulate"}, {"segGroups", list}});
}

void write_label_table(const fs::path& path, const std::vector<RawCategory>& rows,
                       const std::vector<int>& counts, const CategorySet& categories) {
  std::ostringstream out;
  out << "id\traw_"
         "category\tcategory\tcount\tnyu40id\teigen13id\tnyuClass\tnyu40class\teigen13class\t"
         "ModelNet40\tModelNet10\tShapeNetCore55\tsynsetoffset\twnsynsetid\twnsynsetkey\tmpcat40\tm"
         "pcat40index\n";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const Category* c = categories.find(rows[i].nyu40);
    const std::string nyu = c ? c->name : "";
    out << rows[i].id << '\t' << rows[i].name << '\t' << rows[i].name << '\t'
        << (i < counts.size() ? counts[i] : 0) << '\t' << rows[i].nyu40 << "\t\t" << nyu << '\t'
        << nyu << "\t\t\t\t\t\t\t\t\t\n";
  }
  write_text_atomically(path, out.str());
}

}  // namespace pvdb::sim

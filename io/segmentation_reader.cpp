#include "io/segmentation_reader.h"

#include <cmath>
#include <fstream>
#include <map>
#include <set>

#include <nlohmann/json.hpp>

#include "io/error.h"
#include "io/image.h"

namespace pvdb {
namespace fs = std::filesystem;

cv::Mat labels_on_depth_grid(const cv::Mat& labels, const Intrinsics& depth_k,
                             const Intrinsics& label_k_in, int fill) {
  Intrinsics label_k = label_k_in;
  if (label_k.width > 0 && (label_k.width != labels.cols || label_k.height != labels.rows)) {
    // The label image is a resize of the colour image: scale each axis by its own factor.
    const double sx = static_cast<double>(labels.cols) / label_k.width;
    const double sy = static_cast<double>(labels.rows) / label_k.height;
    label_k.fx *= sx;
    label_k.cx = (label_k.cx + 0.5) * sx - 0.5;
    label_k.fy *= sy;
    label_k.cy = (label_k.cy + 0.5) * sy - 0.5;
    label_k.width = labels.cols;
    label_k.height = labels.rows;
  }
  const bool same_grid = labels.cols == depth_k.width && labels.rows == depth_k.height;
  const bool same_camera = label_k.fx == depth_k.fx && label_k.fy == depth_k.fy &&
                           label_k.cx == depth_k.cx && label_k.cy == depth_k.cy;
  if (same_grid && (same_camera || label_k_in.fx <= 0)) return labels;
  cv::Mat out(depth_k.height, depth_k.width, CV_32S, cv::Scalar(fill));
  for (int v = 0; v < depth_k.height; ++v) {
    const int lv = static_cast<int>(std::lround((v - depth_k.cy) / depth_k.fy * label_k.fy + label_k.cy));
    if (lv < 0 || lv >= labels.rows) continue;
    for (int u = 0; u < depth_k.width; ++u) {
      const int lu = static_cast<int>(std::lround((u - depth_k.cx) / depth_k.fx * label_k.fx + label_k.cx));
      if (lu < 0 || lu >= labels.cols) continue;
      out.at<int>(v, u) = labels.at<int>(lv, lu);
    }
  }
  return out;
}

namespace {

class PanopticReader : public SegmentationReader {
 public:
  PanopticReader(fs::path dir, CategorySet categories)
      : dir_(std::move(dir)), categories_(std::move(categories)) {
    if (!fs::is_directory(dir_))
      throw MissingInputError(dir_.string(), "segmentation directory does not exist");
  }

  SegmentationFrame read(int number, const Intrinsics& depth_k,
                         const Intrinsics& label_k) const override {
    const fs::path png = dir_ / (std::to_string(number) + ".png");
    const fs::path json_path = dir_ / (std::to_string(number) + ".json");
    const cv::Mat rgb = read_label_image(png.string());
    if (rgb.type() != CV_8UC3) throw InputError(png.string(), "COCO panoptic PNG must be 8-bit RGB");
    std::ifstream in(json_path);
    if (!in) throw MissingInputError(json_path.string(), "segments JSON is missing");
    nlohmann::json j;
    try {
      in >> j;
    } catch (const nlohmann::json::exception& e) {
      throw InputError(json_path.string(), "malformed JSON (" + std::string(e.what()).substr(0, 60) + ")");
    }
    const nlohmann::json* infos = nullptr;
    if (j.is_object() && j.contains("segments_info") && j["segments_info"].is_array())
      infos = &j["segments_info"];
    if (!infos) throw InputError(json_path.string(), "expected a \"segments_info\" array");

    SegmentationFrame frame;
    std::map<int, int> index_of_id;  // panoptic id -> segment index
    std::set<int> listed;            // every integer id of the JSON, usable or not
    // An RGB-encoded id lies in [0, 2^24); category ids are ints. Anything else cannot match.
    auto in_range = [](const nlohmann::json& v, long long hi) {
      return v.is_number_integer() && v.get<long long>() >= 0 && v.get<long long>() <= hi;
    };
    for (const auto& info : *infos) {
      if (info.is_object() && info.contains("id") && in_range(info["id"], 0xFFFFFF))
        listed.insert(info["id"].get<int>());
      if (!info.is_object() || !info.contains("id") || !in_range(info["id"], 0xFFFFFF) ||
          !info.contains("category_id") || !in_range(info["category_id"], 0x7FFFFFFF)) {
        frame.warnings.push_back(json_path.string() +
                                 ": segment without an integer id (0..2^24-1) and category_id ignored");
        continue;
      }
      const int id = info["id"].get<int>();
      const int category = info["category_id"].get<int>();
      const Category* c = categories_.find(category);
      if (!c) {
        frame.warnings.push_back(json_path.string() + ": unknown category " + std::to_string(category) +
                                 " (segment " + std::to_string(id) + " is void)");
        continue;
      }
      Segment s;
      s.category_id = category;
      s.is_thing = c->is_thing;
      if (info.contains("score") && info["score"].is_number()) s.score = info["score"].get<float>();
      index_of_id[id] = static_cast<int>(frame.segments.size());
      frame.segments.push_back(s);
    }
    cv::Mat index(rgb.rows, rgb.cols, CV_32S);
    std::map<int, bool> missing;
    for (int v = 0; v < rgb.rows; ++v) {
      const cv::Vec3b* row = rgb.ptr<cv::Vec3b>(v);
      int* out = index.ptr<int>(v);
      int last_id = -1, last_index = -1;
      for (int u = 0; u < rgb.cols; ++u) {
        const int id = row[u][0] + 256 * row[u][1] + 65536 * row[u][2];
        if (id != last_id) {
          last_id = id;
          auto it = index_of_id.find(id);
          last_index = it == index_of_id.end() ? -1 : it->second;
          if (id != 0 && it == index_of_id.end()) missing[id] = true;
        }
        out[u] = id == 0 ? -1 : last_index;
      }
    }
    for (const auto& [id, unused] : missing) {
      if (!listed.count(id)) {
        frame.warnings.push_back(png.string() + ": segment id " + std::to_string(id) +
                                 " is not in the JSON (void)");
      }
    }
    frame.segment_index = labels_on_depth_grid(index, depth_k, label_k, -1);
    return frame;
  }

 private:
  fs::path dir_;
  CategorySet categories_;
};

class ScanNetGtReader : public SegmentationReader {
 public:
  ScanNetGtReader(fs::path root, LabelTable table, CategorySet categories)
      : root_(std::move(root)), table_(std::move(table)), categories_(std::move(categories)) {
    for (const char* d : {"label-filt", "instance-filt"})
      if (!fs::is_directory(root_ / d))
        throw MissingInputError((root_ / d).string(),
                                "ScanNet 2D ground-truth directory does not exist");
  }

  SegmentationFrame read(int number, const Intrinsics& depth_k,
                         const Intrinsics& label_k) const override {
    const fs::path label_png = root_ / "label-filt" / (std::to_string(number) + ".png");
    const fs::path instance_png = root_ / "instance-filt" / (std::to_string(number) + ".png");
    const cv::Mat labels = read_label_image(label_png.string());
    const cv::Mat instances = read_label_image(instance_png.string());
    if (labels.channels() != 1) throw InputError(label_png.string(), "label image must be single-channel");
    if (instances.channels() != 1)
      throw InputError(instance_png.string(), "instance image must be single-channel");
    if (labels.size() != instances.size())
      throw InputError(instance_png.string(), "instance image size differs from its label image");
    cv::Mat raw_labels, raw_instances;
    labels.convertTo(raw_labels, CV_32S);
    instances.convertTo(raw_instances, CV_32S);

    SegmentationFrame frame;
    std::map<int, int> stuff_segment;                  // category -> segment
    std::map<int, std::map<int, int>> thing_classes;   // instance -> category -> pixels
    std::map<int, int> unknown_raw;
    cv::Mat key(labels.rows, labels.cols, CV_32S, cv::Scalar(-1));
    // First pass: category per pixel; remember instance/category pixel counts.
    cv::Mat category(labels.rows, labels.cols, CV_32S, cv::Scalar(0));
    for (int v = 0; v < labels.rows; ++v)
      for (int u = 0; u < labels.cols; ++u) {
        const int raw = raw_labels.at<int>(v, u);
        if (raw == 0) continue;
        const int nyu = table_.nyu40_of_id(raw);
        const Category* c = categories_.find(nyu);
        if (!c) {
          if (nyu == 0) ++unknown_raw[raw];
          continue;
        }
        category.at<int>(v, u) = nyu;
        if (c->is_thing) {
          const int inst = raw_instances.at<int>(v, u);
          if (inst > 0) ++thing_classes[inst][nyu];
        }
      }
    std::map<int, int> thing_segment;  // instance -> segment
    for (const auto& [inst, counts] : thing_classes) {
      int best = 0, best_count = -1;
      for (const auto& [cat, n] : counts)
        if (n > best_count) best = cat, best_count = n;
      thing_segment[inst] = static_cast<int>(frame.segments.size());
      frame.segments.push_back(Segment{best, true, 1.0f});
    }
    for (int v = 0; v < labels.rows; ++v)
      for (int u = 0; u < labels.cols; ++u) {
        const int cat = category.at<int>(v, u);
        if (cat == 0) continue;
        const Category* c = categories_.find(cat);
        if (c->is_thing) {
          const int inst = raw_instances.at<int>(v, u);
          if (inst > 0) key.at<int>(v, u) = thing_segment[inst];
        } else {
          auto it = stuff_segment.find(cat);
          if (it == stuff_segment.end()) {
            it = stuff_segment.emplace(cat, static_cast<int>(frame.segments.size())).first;
            frame.segments.push_back(Segment{cat, false, 1.0f});
          }
          key.at<int>(v, u) = it->second;
        }
      }
    for (const auto& [raw, n] : unknown_raw)
      frame.warnings.push_back(label_png.string() + ": raw id " + std::to_string(raw) +
                               " is not in the label table (" + std::to_string(n) + " pixels void)");
    frame.segment_index = labels_on_depth_grid(key, depth_k, label_k, -1);
    return frame;
  }

 private:
  fs::path root_;
  LabelTable table_;
  CategorySet categories_;
};

}  // namespace

std::unique_ptr<SegmentationReader> make_panoptic_reader(const fs::path& dir, CategorySet categories) {
  return std::make_unique<PanopticReader>(dir, std::move(categories));
}

std::unique_ptr<SegmentationReader> make_scannet_gt_reader(const fs::path& sequence, LabelTable table,
                                                           CategorySet categories) {
  return std::make_unique<ScanNetGtReader>(sequence, std::move(table), std::move(categories));
}

std::unique_ptr<SegmentationReader> open_segmentation_reader(const std::string& kind,
                                                             const fs::path& root,
                                                             const std::string& dir,
                                                             const std::string& categories,
                                                             const std::string& label_map) {
  if (kind == "none") return nullptr;
  if (kind == "panoptic") {
    const fs::path folder = dir.empty() ? root / "panoptic" : fs::path(dir);
    const fs::path cats =
        categories.empty() ? root / "panoptic_categories.json" : fs::path(categories);
    return make_panoptic_reader(folder, CategorySet::read_json(cats.string()));
  }
  if (kind == "scannet-gt") {
    if (label_map.empty())
      throw InputError("--label-map", "required with --segmentation scannet-gt");
    const CategorySet cats =
        categories.empty() ? CategorySet::scannet20() : CategorySet::read_json(categories);
    return make_scannet_gt_reader(root, read_label_table(label_map), cats);
  }
  throw InputError("--segmentation", "must be none, panoptic or scannet-gt, not '" + kind + "'");
}

}  // namespace pvdb

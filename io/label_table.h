#pragma once
// ScanNet label tables (tab-separated, one header line), version detected from the header:
//  - v1 `scannet-labels.combined.tsv`: `id`, `category`, ..., `nyu40id`; names are `category`
//  - v2 `scannetv2-labels.combined.tsv`: `id`, `raw_category`, `category`, ..., `nyu40id`;
//    names are `raw_category`
// They map ScanNet raw category ids (label-filt images, labels.ply) and the raw names of
// aggregation segGroups to nyu40 ids. Lookups never throw (0 = unannotated); a malformed file is
// an InputError naming it.
#include <filesystem>
#include <string>
#include <unordered_map>

namespace pvdb {

enum class LabelTableVersion { kV1, kV2 };

class LabelTable {
 public:
  LabelTable(LabelTableVersion version, std::unordered_map<int, int> nyu40_by_id,
             std::unordered_map<std::string, int> nyu40_by_name);

  LabelTableVersion version() const { return version_; }
  // nyu40 id of a raw category id; 0 (unannotated) when the id is absent or has no nyu40 id.
  int nyu40_of_id(int raw_id) const;
  // nyu40 id of a raw category name (v1: `category`, v2: `raw_category`, exact match); 0 when
  // the name is absent or has no nyu40 id.
  int nyu40_of_name(const std::string& name) const;
  std::size_t size() const { return nyu40_by_id_.size(); }  // distinct raw ids

 private:
  LabelTableVersion version_;
  std::unordered_map<int, int> nyu40_by_id_;
  std::unordered_map<std::string, int> nyu40_by_name_;
};

// Reads a v1 or v2 table; an id or name on several rows takes its last row's nyu40 id (as
// ScanNet's read_label_mapping; v2 repeats ids). Throws InputError naming the file when it is
// missing or empty, its header has neither layout, or a row has a non-integer id or nyu40id.
LabelTable read_label_table(const std::filesystem::path& path);

}  // namespace pvdb

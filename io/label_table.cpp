#include "io/label_table.h"

#include <charconv>
#include <fstream>
#include <vector>

#include "io/error.h"

namespace pvdb {

namespace {
std::vector<std::string> split_tabs(std::string line) {
  if (!line.empty() && line.back() == '\r') line.pop_back();
  std::vector<std::string> fields;
  std::size_t start = 0;
  for (;;) {
    const std::size_t tab = line.find('\t', start);
    fields.push_back(line.substr(start, tab == std::string::npos ? tab : tab - start));
    if (tab == std::string::npos) return fields;
    start = tab + 1;
  }
}

int column_of(const std::vector<std::string>& header, const std::string& name) {
  for (std::size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

bool parse_int(const std::string& s, int& value) {
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  return ec == std::errc() && ptr == s.data() + s.size();
}
}  // namespace

LabelTable::LabelTable(LabelTableVersion version, std::unordered_map<int, int> nyu40_by_id,
                       std::unordered_map<std::string, int> nyu40_by_name)
    : version_(version),
      nyu40_by_id_(std::move(nyu40_by_id)),
      nyu40_by_name_(std::move(nyu40_by_name)) {}

int LabelTable::nyu40_of_id(int raw_id) const {
  const auto it = nyu40_by_id_.find(raw_id);
  return it == nyu40_by_id_.end() ? 0 : it->second;
}

int LabelTable::nyu40_of_name(const std::string& name) const {
  const auto it = nyu40_by_name_.find(name);
  return it == nyu40_by_name_.end() ? 0 : it->second;
}

LabelTable read_label_table(const std::filesystem::path& path) {
  const std::string where = path.string();
  std::ifstream in(path);
  if (!in) throw InputError(where, "cannot open label table");
  std::string line;
  if (!std::getline(in, line)) throw InputError(where, "label table is empty");
  const std::vector<std::string> header = split_tabs(line);
  const int id_column = column_of(header, "id");
  const int nyu40_column = column_of(header, "nyu40id");
  const int raw_column = column_of(header, "raw_category");
  const int category_column = column_of(header, "category");
  if (id_column < 0 || nyu40_column < 0 || (raw_column < 0 && category_column < 0)) {
    throw InputError(where,
                     "header has neither the v1 (id, category, ..., nyu40id) nor the v2 (id, "
                     "raw_category, category, ..., nyu40id) label table columns");
  }
  const LabelTableVersion version =
      raw_column >= 0 ? LabelTableVersion::kV2 : LabelTableVersion::kV1;
  const int name_column = raw_column >= 0 ? raw_column : category_column;

  std::unordered_map<int, int> by_id;
  std::unordered_map<std::string, int> by_name;
  for (int line_number = 2; std::getline(in, line); ++line_number) {
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> fields = split_tabs(line);
    const auto field = [&](int column) {
      return column < static_cast<int>(fields.size()) ? fields[column] : std::string();
    };
    const std::string at = "line " + std::to_string(line_number) + ": ";
    int id = 0;
    if (!parse_int(field(id_column), id)) {
      throw InputError(where, at + "id '" + field(id_column) + "' is not an integer");
    }
    int nyu40 = 0;  // an empty nyu40id means unannotated
    const std::string nyu40_text = field(nyu40_column);
    if (!nyu40_text.empty() && !parse_int(nyu40_text, nyu40)) {
      throw InputError(where, at + "nyu40id '" + nyu40_text + "' is not an integer");
    }
    by_id[id] = nyu40;  // a repeated id or name keeps its last row, as ScanNet's scripts do
    by_name[field(name_column)] = nyu40;
  }
  return LabelTable(version, std::move(by_id), std::move(by_name));
}

}  // namespace pvdb

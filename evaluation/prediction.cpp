#include "evaluation/prediction.h"

#include <algorithm>
#include <cctype>
#include <string>

#include "io/error.h"

namespace pvdb::evaluation {

LabelledPoints labelled_surface(const Mapper& map) {
  Mesh mesh = map.mesh();
  return LabelledPoints{std::move(mesh.vertices), std::move(mesh.instances),
                        std::move(mesh.labels)};
}

LabelledPoints read_prediction(const std::filesystem::path& path) {
  std::string extension = path.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (extension != ".ply" && extension != ".vdb") {
    throw InputError(path.string(),
                     "unsupported prediction format (expected a .ply mesh with vertex "
                     "properties instance and label, or a .vdb map)");
  }
  if (!std::filesystem::exists(path))
    throw MissingInputError(path.string(), "prediction not found");
  if (extension == ".ply") return read_labelled_ply(path);
  return labelled_surface(Mapper::load(path));
}

}  // namespace pvdb::evaluation

// Python: evaluate(), 3D panoptic quality of a map on ScanNet ground truth, as the CLI's evaluate.
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "evaluation/panoptic_quality.h"
#include "evaluation/prediction.h"
#include "evaluation/report.h"
#include "io/label_table.h"
#include "io/scannet_gt.h"
#include "python/arrays.h"
#include "python/bindings.h"
#include "python/mapper_handle.h"

namespace pvdb::python {

void bind_evaluate(py::module_& m) {
  m.def(
      "evaluate",
      [](const py::object& prediction, const std::filesystem::path& gt, const std::string& scene,
         const std::filesystem::path& label_map, const std::string& protocol_name,
         double max_distance) {
        if (protocol_name != "default" && protocol_name != "tut")
          throw py::value_error("protocol must be default or tut, not '" + protocol_name + "'");
        if (!(max_distance >= 0))
          throw py::value_error("max_distance must be >= 0 (0: the protocol's own)");
        const auto protocol =
            protocol_name == "tut" ? evaluation::Protocol::kTut : evaluation::Protocol::kDefault;
        evaluation::LabelledPoints points;
        if (py::isinstance<MapperHandle>(prediction)) {
          MapperHandle& map = prediction.cast<MapperHandle&>();
          py::gil_scoped_release unlocked;
          const std::lock_guard<std::mutex> guard(map.lock);
          points = evaluation::labelled_surface(map.mapper);
        } else {
          const auto path = prediction.cast<std::filesystem::path>();
          py::gil_scoped_release unlocked;
          points = evaluation::read_prediction(path);
        }
        nlohmann::json report;
        {
          py::gil_scoped_release unlocked;
          const LabelTable table = read_label_table(label_map);
          const CategorySet categories = CategorySet::scannet20();
          const ScanNetScene truth = read_scannet_gt(gt, scene, table);
          const double limit = evaluation::transfer_limit(protocol, max_distance);
          const evaluation::Transfer transfer =
              evaluation::transfer_labels(points, truth.mesh.vertices, static_cast<float>(limit));
          const evaluation::PanopticCounts counts = evaluation::count_matches(
              {truth.mesh.instances, truth.mesh.labels}, transfer.labels, categories, protocol);
          report =
              evaluation::report_json(evaluation::summarize(counts, categories, protocol), {scene});
          report["max_distance"] =
              std::isfinite(limit) ? nlohmann::json(limit) : nlohmann::json(nullptr);
          report["gt_vertices_beyond_max_distance"] = transfer.beyond_max_distance;
        }
        return json_object(report.dump());
      },
      py::arg("prediction"), py::arg("gt"), py::arg("scene"), py::arg("label_map"),
      py::arg("protocol") = "default", py::arg("max_distance") = 0.0,
      "3D panoptic quality of a Mapper (or a map .vdb / mesh .ply path) on the ScanNet scene "
      "`scene` under `gt`, as `panopticvdb evaluate --json` reports it (PQ / SQ / RQ in percent "
      "for all, things, stuff and per class). max_distance 0: 0.10 m, or none under tut");
}

}  // namespace pvdb::python

#pragma once
// 3D panoptic quality on ground-truth vertices, two protocols.
//
// kDefault (panopticapi rules on vertices): a segment is the set of vertices sharing (label,
// instance), for labels in the category set (others are void). Segments under
// kMinSegmentVertices are ignored: small GT segments become void, small predicted ones are
// dropped. A predicted and a GT segment match when their classes agree and
// IoU = |P∩G| / (|P| + |G| - |P∩G| - |P∩void|) > 0.5. Unmatched GT = FN; an unmatched prediction
// is FP unless more than half of it lies on GT void. Class means run over classes with
// TP + FP + FN > 0.
//
// kTut (the evaluator of Raivio & Rahtu, quirks included): a segment is the set of vertices
// sharing an instance id (0 included), its label that of its first vertex; segments under
// kMinSegmentVertices are dropped on both sides; plain IoU > 0.5 matches regardless of class;
// a matched GT is a TP when the labels agree and counts nowhere otherwise (nor does its
// prediction); unmatched GT = FN, unmatched prediction = FP; no void rule. A class without TP
// scores 0, and means divide by the number of classes in the set (all, things, stuff).
//
// Per class: PQ = ΣIoU / (TP + FP/2 + FN/2), SQ = ΣIoU / TP, RQ = TP / (TP + FP/2 + FN/2).
#include <map>
#include <optional>
#include <vector>

#include "evaluation/transfer.h"
#include "io/categories.h"

namespace pvdb::evaluation {

enum class Protocol { kDefault, kTut };

inline constexpr std::size_t kMinSegmentVertices = 100;

// Segments smaller than these (vertices or points) are ignored as the protocols describe. Point
// GT (LiDAR, as semantic-kitti-api scores it): things under 50 points, stuff of any size.
struct SegmentMinimum {
  std::size_t things = kMinSegmentVertices, stuff = kMinSegmentVertices;
};
inline constexpr SegmentMinimum kPointSegmentMinimum{50, 1};

// How far (metres) a GT vertex may lie from the prediction and still take its labels: `given`
// when positive, else the protocol's own: 0.10 m by default, none (+inf) under kTut, as the
// paper's evaluator transfers.
double transfer_limit(Protocol protocol, double given);

struct ClassCounts {
  long long tp = 0, fp = 0, fn = 0;
  double iou_sum = 0;  // over TPs
};

// Class id -> counts, for the classes of the category set that occur.
using PanopticCounts = std::map<int, ClassCounts>;

// Matches the segments of one scene. `gt` and `prediction` label the same vertices (equal
// lengths, else std::invalid_argument); `minimum` replaces kMinSegmentVertices per kind.
PanopticCounts count_matches(const PanopticLabels& gt, const PanopticLabels& prediction,
                             const CategorySet& categories, Protocol protocol,
                             SegmentMinimum minimum = {});

// Pools scenes: adds every class's counts of `scene` into `total`.
void accumulate(PanopticCounts& total, const PanopticCounts& scene);

// Quality in percent; unset when no class counts towards the mean (default protocol only).
struct Quality {
  std::optional<double> pq, sq, rq;
  int classes = 0;  // the classes the mean runs over
};

struct ClassResult {
  Category category;
  ClassCounts counts;
  Quality quality;  // `classes` is 1 when the class counts towards the means, else 0
};

struct PanopticSummary {
  Protocol protocol = Protocol::kDefault;
  Quality all, things, stuff;
  std::vector<ClassResult> classes;  // every class of the set, in set order
};

PanopticSummary summarize(const PanopticCounts& counts, const CategorySet& categories,
                          Protocol protocol);

}  // namespace pvdb::evaluation

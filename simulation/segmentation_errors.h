#pragma once
// A model of a 2D panoptic segmenter's output, made from exact per-pixel object labels. At
// strength 0 the output is the exact panoptic labelling (one segment per visible thing object,
// one per stuff class present); at strength s > 0, independently per frame:
//  - touching objects of the same thing class merge (under-segmentation), p = 0.4 s per pair;
//  - thing segments are missed, p = s (0.05 + 0.6 exp(-area / (0.004 image area))): small
//    objects far more often;
//  - thing segments take a confusable class (chair <-> sofa, table <-> desk, ...), p = 0.12 s;
//  - large thing segments split in two across their major axis (over-segmentation), p = 0.15 s;
//  - boundaries shift by a smooth random field of up to 4 s pixels;
// and segment ids are random 24-bit numbers in every frame, as nothing links them across frames.
// Every random draw comes from the Rng passed in, so its state fixes the output.
//
// With ErrorCoherence (episode_frames > 0) the same kinds of error follow a second model, closer
// to a network that repeats its mistake on similar views: an object's miss, class, split and
// bleed draws (and a touching pair's merge draw) hold for episodes of episode_frames consecutive
// frames, offset per object, so an error persists for a stretch of the sequence; a miss keeps its
// size dependence (one uniform per episode against this frame's p_miss). It adds bleeding masks:
// per episode with p = 0.2 s an object's mask grows by 1 + 3 s pixels into void and stuff pixels.
// Those draws come from streams of (seed, object, episode), not from the Rng passed in.
//
// ErrorCoherence::detector adds three errors a trained detector makes and the models above do not
// (each drawn per frame, or per episode under the coherent model, from streams of (seed, object,
// frame or episode), so the other draws stay as they were):
//  - clutter: an object of a category outside the set (a box, a lamp, a bag: void in the ground
//    truth) covering at least 0.2 % of the image is detected as a thing, p = 0.3 s per object,
//    always as the same thing class (one draw per object and seed);
//  - truncated masks: a thing segment loses the pixels beyond a random line across it (k sigma
//    from its centroid along a random direction, k uniform in [0, 0.8]: 20-50 % of it), p = 0.25 s;
//  - shifted borders: of two touching same-class segments not merged, one takes the other's pixels
//    within 4 + 12 s pixels of its own mask, p = 0.3 s per pair.
//
// ErrorCoherence::missed_stuff (p) fills a missed thing's pixels, with probability p per object
// (per frame, or per episode under the coherent model, from its own stream), with the stuff
// segment most common within 6 pixels around its mask, as a panoptic head's semantic branch
// labels the pixels no instance mask claims; without stuff around, or otherwise, they stay void.
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "io/categories.h"
#include "simulation/random.h"

namespace pvdb::sim {

struct PanopticSegment {
  std::uint32_t id = 0;  // 1 .. 2^24 - 1, unique within the frame
  int category = 0;
  bool is_thing = true;
  int area = 0;  // pixels
};

struct PanopticImage {
  cv::Mat ids;  // CV_32S segment id per pixel, 0 = void
  std::vector<PanopticSegment> segments;
};

// The kinds of error above, one bit each, to study one regime at a time. A kind left out is drawn
// as usual but not applied, so every other kind makes the same errors as with all of them.
enum ErrorKind : unsigned {
  kMergeErrors = 1u << 0,     // under-segmentation
  kMissErrors = 1u << 1,      // missed segments
  kClassErrors = 1u << 2,     // confusable classes
  kSplitErrors = 1u << 3,     // over-segmentation
  kBoundaryErrors = 1u << 4,  // boundary jitter
  kBleedErrors = 1u << 5,     // bleeding masks (coherent model)
  kClutterErrors = 1u << 6,   // detector: clutter
  kTruncateErrors = 1u << 7,  // detector: truncated masks
  kBorderErrors = 1u << 8,    // detector: shifted borders
  kAllErrors = (1u << 9) - 1,
};
// "merge,miss,class,split,boundary,bleed,clutter,truncate,border" (any subset, or "all") -> bits;
// throws std::invalid_argument naming an unknown kind.
unsigned parse_error_kinds(const std::string& list);

// The error model's choices beyond its strength: the coherent model's episode clock
// (episode_frames 0: errors independent per frame), the detector's errors, the kinds applied.
struct ErrorCoherence {
  int episode_frames = 0;
  std::uint64_t seed = 0;
  int frame = 0;
  bool detector = false;  // also the detector's errors: clutter, truncated masks, shifted borders
  unsigned kinds = kAllErrors;
  double missed_stuff = 0;  // share of missed things whose pixels take the stuff around them
};

// object_map: CV_32S object index per pixel, -1 none. object_category: category id of each
// object in `categories`; objects whose category is not in the set are void.
PanopticImage predict_panoptic(const cv::Mat& object_map, const std::vector<int>& object_category,
                               const CategorySet& categories, double strength, Rng& rng,
                               const ErrorCoherence& coherence = {});

}  // namespace pvdb::sim

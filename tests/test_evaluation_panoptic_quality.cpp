// Panoptic quality, both protocols, on hand-built vertex labellings with hand-computed answers.
#include <catch2/catch.hpp>

#include "evaluation/panoptic_quality.h"
#include "evaluation/report.h"

using namespace pvdb::evaluation;

namespace {
constexpr int kWall = 1, kFloor = 2, kChair = 5, kTable = 7;

// Vertices appended in runs: `count` vertices with these GT and predicted (label, instance).
struct Scene {
  PanopticLabels gt, prediction;
  Scene& add(int gt_label, int gt_instance, int pred_label, int pred_instance, int count) {
    for (int i = 0; i < count; ++i) {
      gt.labels.push_back(gt_label);
      gt.instances.push_back(gt_instance);
      prediction.labels.push_back(pred_label);
      prediction.instances.push_back(pred_instance);
    }
    return *this;
  }
  PanopticCounts counts(Protocol p) const {
    return count_matches(gt, prediction, pvdb::CategorySet::scannet20(), p);
  }
};

const ClassCounts& at(const PanopticCounts& c, int label) { return c.at(label); }

PanopticSummary summary_of(const PanopticCounts& c, Protocol p) {
  return summarize(c, pvdb::CategorySet::scannet20(), p);
}

const ClassResult& class_result(const PanopticSummary& s, int id) {
  for (const auto& r : s.classes) {
    if (r.category.id == id) return r;
  }
  throw std::logic_error("no class");
}

Scene split_instance() {
  // GT chair of 250 vertices predicted as two chairs: 150 (IoU 150/250 = 0.6) and 100 (0.4).
  return Scene().add(kChair, 1, kChair, 10, 150).add(kChair, 1, kChair, 11, 100);
}

Scene merged_pair() {
  // GT chairs of 200 and 120 vertices predicted as one chair: IoU 200/320 = 0.625 and 0.375.
  return Scene().add(kChair, 1, kChair, 5, 200).add(kChair, 2, kChair, 5, 120);
}

Scene class_swap() {
  // GT chair of 200 vertices predicted as a table on exactly its vertices.
  return Scene().add(kChair, 1, kTable, 7, 200);
}
}  // namespace

TEST_CASE("GT against itself scores 100", "[evaluation][pq]") {
  Scene s;
  s.add(kWall, 50, kWall, 50, 300).add(kFloor, 51, kFloor, 51, 200);
  s.add(kChair, 1, kChair, 1, 150).add(kChair, 2, kChair, 2, 120).add(kTable, 3, kTable, 3, 100);
  s.add(0, 0, 0, 0, 80);  // void
  const PanopticSummary d = summary_of(s.counts(Protocol::kDefault), Protocol::kDefault);
  CHECK(*d.all.pq == Approx(100));
  CHECK(*d.all.sq == Approx(100));
  CHECK(*d.all.rq == Approx(100));
  CHECK(d.all.classes == 4);
  CHECK(*d.things.pq == Approx(100));
  CHECK(*d.stuff.pq == Approx(100));
  CHECK(class_result(d, kChair).counts.tp == 2);
  // tut divides by every class of the set: 4 present of 20, 2 of 18 things, 2 of 2 stuff
  const PanopticSummary t = summary_of(s.counts(Protocol::kTut), Protocol::kTut);
  CHECK(*t.all.pq == Approx(20));
  CHECK(*t.things.pq == Approx(200.0 / 18));
  CHECK(*t.stuff.pq == Approx(100));

  // a scene with all 20 classes scores 100 in both protocols
  Scene full;
  int instance = 1;
  const pvdb::CategorySet categories = pvdb::CategorySet::scannet20();
  for (const auto& c : categories.all()) {
    full.add(c.id, instance, c.id, instance, 100 + instance);
    ++instance;
  }
  for (Protocol p : {Protocol::kDefault, Protocol::kTut}) {
    const PanopticSummary f = summary_of(full.counts(p), p);
    CHECK(*f.all.pq == Approx(100));
    CHECK(*f.all.sq == Approx(100));
    CHECK(*f.all.rq == Approx(100));
    CHECK(*f.things.pq == Approx(100));
    CHECK(*f.stuff.pq == Approx(100));
    CHECK(f.all.classes == 20);
  }
}

TEST_CASE("split instance: one TP at IoU 0.6 and one FP", "[evaluation][pq]") {
  for (Protocol p : {Protocol::kDefault, Protocol::kTut}) {
    const PanopticCounts c = split_instance().counts(p);
    CHECK(at(c, kChair).tp == 1);
    CHECK(at(c, kChair).fp == 1);
    CHECK(at(c, kChair).fn == 0);
    CHECK(at(c, kChair).iou_sum == Approx(0.6));
    const PanopticSummary summary = summary_of(c, p);
    const ClassResult& r = class_result(summary, kChair);
    CHECK(*r.quality.pq == Approx(40));  // 0.6 / (1 + 1/2)
    CHECK(*r.quality.sq == Approx(60));
    CHECK(*r.quality.rq == Approx(200.0 / 3));
  }
  CHECK(*summary_of(split_instance().counts(Protocol::kDefault), Protocol::kDefault).all.pq ==
        Approx(40));
  CHECK(*summary_of(split_instance().counts(Protocol::kTut), Protocol::kTut).all.pq == Approx(2));
}

TEST_CASE("merged pair: one TP at IoU 0.625 and one FN", "[evaluation][pq]") {
  for (Protocol p : {Protocol::kDefault, Protocol::kTut}) {
    const PanopticCounts c = merged_pair().counts(p);
    CHECK(at(c, kChair).tp == 1);
    CHECK(at(c, kChair).fp == 0);
    CHECK(at(c, kChair).fn == 1);
    CHECK(*class_result(summary_of(c, p), kChair).quality.pq == Approx(62.5 / 1.5));
  }
}

TEST_CASE("class swap: FP + FN by default, nothing in tut", "[evaluation][pq]") {
  const PanopticCounts d = class_swap().counts(Protocol::kDefault);
  CHECK(at(d, kChair).fn == 1);
  CHECK(at(d, kChair).tp == 0);
  CHECK(at(d, kTable).fp == 1);
  const PanopticSummary ds = summary_of(d, Protocol::kDefault);
  CHECK(*ds.all.pq == Approx(0));
  CHECK(ds.all.classes == 2);
  CHECK_FALSE(ds.stuff.pq.has_value());  // no stuff class counted

  const PanopticCounts t = class_swap().counts(Protocol::kTut);
  for (const auto& [label, c] : t) {
    INFO("class " << label);
    CHECK(c.tp + c.fp + c.fn == 0);
  }
  CHECK(*summary_of(t, Protocol::kTut).all.pq == Approx(0));
}

TEST_CASE("a prediction mostly on void is ignored, void is cut from the union",
          "[evaluation][pq]") {
  // GT chair 200 + void 250. Predicted chair on the chair and 100 void vertices: IoU =
  // 200 / (300 + 200 - 200 - 100) = 1. Predicted table entirely on the other 150 void.
  Scene s;
  s.add(kChair, 1, kChair, 3, 200).add(0, 0, kChair, 3, 100).add(0, 0, kTable, 4, 150);
  const PanopticCounts d = s.counts(Protocol::kDefault);
  CHECK(at(d, kChair).tp == 1);
  CHECK(at(d, kChair).iou_sum == Approx(1.0));
  CHECK(d.count(kTable) == 0);
  CHECK(*summary_of(d, Protocol::kDefault).all.pq == Approx(100));
  // tut has no void rule: plain IoU 200/300, and the table matches the void segment (instance
  // 0, 150/250 = 0.6) across classes, counted nowhere
  const PanopticCounts t = s.counts(Protocol::kTut);
  CHECK(at(t, kChair).tp == 1);
  CHECK(at(t, kChair).iou_sum == Approx(2.0 / 3));
  CHECK(t.count(kTable) == 0);

  // exactly half on void is not "more than half": FP
  Scene half;
  half.add(kFloor, 60, kFloor, 2, 200).add(kFloor, 60, kTable, 4, 100).add(0, 0, kTable, 4, 100);
  const PanopticCounts h = half.counts(Protocol::kDefault);
  CHECK(at(h, kTable).fp == 1);
  CHECK(at(h, kFloor).tp == 1);
  CHECK(at(h, kFloor).iou_sum == Approx(200.0 / 300));
}

TEST_CASE("segments under 100 vertices are ignored on both sides", "[evaluation][pq]") {
  // GT chair of 99 predicted exactly; a predicted table of 99 on the wall; wall IoU 201/300.
  Scene s;
  s.add(kChair, 1, kChair, 5, 99).add(kWall, 40, kWall, 1, 201).add(kWall, 40, kTable, 6, 99);
  for (Protocol p : {Protocol::kDefault, Protocol::kTut}) {
    const PanopticCounts c = s.counts(p);
    CHECK(c.count(kChair) == 0);
    CHECK(c.count(kTable) == 0);
    CHECK(at(c, kWall).tp == 1);
    CHECK(at(c, kWall).iou_sum == Approx(201.0 / 300));
  }
  // 100 vertices is enough
  Scene exact;
  exact.add(kChair, 1, kChair, 5, 100);
  CHECK(at(exact.counts(Protocol::kDefault), kChair).tp == 1);
  CHECK(at(exact.counts(Protocol::kTut), kChair).tp == 1);
  // by default a small GT segment is void: a prediction over it and 100 more chair vertices
  // has IoU 100 / (199 + 100 - 100 - 99) = 1
  Scene small;
  small.add(kChair, 1, kChair, 5, 99).add(kChair, 2, kChair, 5, 100);
  const PanopticCounts sc = small.counts(Protocol::kDefault);
  CHECK(at(sc, kChair).tp == 1);
  CHECK(at(sc, kChair).iou_sum == Approx(1.0));
  CHECK(at(sc, kChair).fn == 0);
}

TEST_CASE("stuff: arbitrary ids, its own mean", "[evaluation][pq]") {
  // GT wall 400 (id 100), floor 200 (id 101); predicted wall (id 1) on 300 wall vertices:
  // IoU 0.75; predicted floor (id 2) on the floor and 100 wall vertices: IoU 200/300.
  Scene s;
  s.add(kWall, 100, kWall, 1, 300).add(kWall, 100, kFloor, 2, 100).add(kFloor, 101, kFloor, 2, 200);
  const PanopticSummary d = summary_of(s.counts(Protocol::kDefault), Protocol::kDefault);
  const double expected = (75.0 + 200.0 / 3) / 2;
  CHECK(*d.stuff.pq == Approx(expected));
  CHECK(*d.all.pq == Approx(expected));
  CHECK_FALSE(d.things.pq.has_value());
  CHECK(d.things.classes == 0);
  const PanopticSummary t = summary_of(s.counts(Protocol::kTut), Protocol::kTut);
  CHECK(*t.stuff.pq == Approx(expected));
  CHECK(*t.all.pq == Approx(expected * 2 / 20));
  CHECK(*t.things.pq == Approx(0));
}

TEST_CASE("pooling two scenes sums the counts per class", "[evaluation][pq]") {
  // scene A: split instance (TP at 0.6, FP); scene B: merged pair (TP at 0.625, FN) followed by a
  // class swap (chair FN, table FP) on other vertices
  Scene b = merged_pair();
  b.add(kChair, 3, kTable, 7, 200);
  PanopticCounts total;
  accumulate(total, split_instance().counts(Protocol::kDefault));
  accumulate(total, b.counts(Protocol::kDefault));
  CHECK(at(total, kChair).tp == 2);
  CHECK(at(total, kChair).fp == 1);
  CHECK(at(total, kChair).fn == 2);
  CHECK(at(total, kChair).iou_sum == Approx(1.225));
  CHECK(at(total, kTable).fp == 1);
  const PanopticSummary s = summary_of(total, Protocol::kDefault);
  const ClassResult& chair = class_result(s, kChair);
  CHECK(*chair.quality.pq == Approx(35));  // 1.225 / (2 + 0.5 + 1)
  CHECK(*chair.quality.sq == Approx(61.25));
  CHECK(*chair.quality.rq == Approx(100 * 2 / 3.5));
  CHECK(*s.all.pq == Approx(17.5));  // chair 35, table 0
  CHECK(*s.things.pq == Approx(17.5));
}

TEST_CASE("reports: JSON fields and markdown rows", "[evaluation][report]") {
  const PanopticSummary s =
      summary_of(split_instance().counts(Protocol::kDefault), Protocol::kDefault);
  const nlohmann::json j = report_json(s, {"a", "b"});
  CHECK(j["protocol"] == "default");
  CHECK(j["scenes"] == nlohmann::json({"a", "b"}));
  CHECK(j["all"]["PQ"].get<double>() == Approx(40));
  CHECK(j["things"]["SQ"].get<double>() == Approx(60));
  CHECK(j["stuff"]["PQ"].is_null());
  REQUIRE(j["classes"].size() == 20);
  CHECK(j["classes"][4]["name"] == "chair");
  CHECK(j["classes"][4]["TP"] == 1);
  CHECK(j["classes"][4]["FP"] == 1);
  CHECK(j["classes"][0]["PQ"].is_null());
  const std::string md = report_markdown(s);
  CHECK_THAT(md, Catch::Contains("| chair | 1 | 1 | 0 | 40.00 | 60.00 | 66.67 |"));
  CHECK_THAT(md, Catch::Contains("| wall | 0 | 0 | 0 | - | - | - |"));
  CHECK_THAT(md, Catch::Contains("| **all** (1 classes) |  |  |  | 40.00 | 60.00 | 66.67 |"));
}

TEST_CASE("point GT minimum: things under 50 points are ignored, stuff of any size counts",
          "[evaluation][pq][points]") {
  // A 40-point chair, a 60-point table and a 40-point wall, each predicted exactly, plus a
  // 30-point predicted chair on GT void.
  Scene s;
  s.add(kChair, 1, kChair, 1, 40).add(kTable, 2, kTable, 2, 60).add(kWall, 0, kWall, 0, 40);
  s.add(0, 0, kChair, 9, 30);
  const auto cats = pvdb::CategorySet::scannet20();
  const PanopticCounts points =
      count_matches(s.gt, s.prediction, cats, Protocol::kDefault, kPointSegmentMinimum);
  CHECK(points.count(kChair) == 0);  // both chairs under 50 points: ignored, neither FN nor FP
  CHECK(at(points, kTable).tp == 1);
  CHECK(at(points, kTable).iou_sum == Approx(1.0));
  CHECK(at(points, kWall).tp == 1);  // stuff: no minimum
  CHECK(at(points, kWall).fp + at(points, kWall).fn == 0);
  // The vertex protocol's 100-vertex minimum ignores all of them.
  CHECK(s.counts(Protocol::kDefault).empty());
  // A 60-point chair is counted, and the unmatched 60-point prediction on GT void is not an FP.
  Scene big;
  big.add(kChair, 1, kChair, 1, 60).add(0, 0, kChair, 9, 60);
  const PanopticCounts c =
      count_matches(big.gt, big.prediction, cats, Protocol::kDefault, kPointSegmentMinimum);
  CHECK(at(c, kChair).tp == 1);
  CHECK(at(c, kChair).fp == 0);
}

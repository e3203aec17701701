// Segmentation readers on hand-built frames: COCO panoptic (PNG ids R + 256 G + 65536 B + JSON)
// and ScanNet 2D ground truth (label-filt + instance-filt + label table), including unknown
// categories, ids missing from the JSON, malformed files and label images of another size.
#include <catch2/catch.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "fixtures.h"
#include "input_error.h"
#include "io/error.h"
#include "io/segmentation_reader.h"

namespace fs = std::filesystem;
using namespace pvdb;
using namespace pvdb::testing;

namespace {

CategorySet room_categories() {
  return CategorySet({{1, "wall", false}, {5, "chair", true}, {7, "table", true}});
}

constexpr int kA = 1 + 2 * 256 + 3 * 65536;  // all three channels matter
constexpr int kB = 7;
constexpr int kC = 300;        // category 99: unknown
constexpr int kD = 2 * 65536;  // in the PNG, not in the JSON

// 8x6: rows 0-1 A, row 2-3 left B / right C, row 4 D, row 5 void.
cv::Mat hand_built_ids() {
  cv::Mat ids(6, 8, CV_32S, cv::Scalar(0));
  ids.rowRange(0, 2).setTo(kA);
  ids(cv::Rect(0, 2, 4, 2)).setTo(kB);
  ids(cv::Rect(4, 2, 4, 2)).setTo(kC);
  ids.row(4).setTo(kD);
  return ids;
}

const std::string kHandJson =
    "{\"segments_info\": [{\"id\": " + std::to_string(kA) +
    ", \"category_id\": 5, \"score\": 0.8, \"isthing\": 1}, {\"id\": " + std::to_string(kB) +
    ", \"category_id\": 1}, {\"id\": " + std::to_string(kC) +
    ", \"category_id\": 99}, {\"id\": 555, \"category_id\": 7}]}";

}  // namespace

TEST_CASE("COCO panoptic: ids from RGB, categories, scores, unknown category and missing id") {
  const fs::path dir = fresh_dir("seg_panoptic");
  write_panoptic_frame(dir, 4, hand_built_ids(), kHandJson);
  const auto reader = make_panoptic_reader(dir, room_categories());
  const Intrinsics k = test_camera(8, 6);
  const SegmentationFrame f = reader->read(4, k, k);

  REQUIRE(f.segments.size() == 3);  // A, B, 555 (C's category is unknown)
  CHECK(f.segments[0].category_id == 5);
  CHECK(f.segments[0].is_thing);
  CHECK(f.segments[0].score == Approx(0.8f));
  CHECK(f.segments[1].category_id == 1);
  CHECK_FALSE(f.segments[1].is_thing);
  CHECK(f.segments[1].score == 1.0f);
  CHECK(f.segments[2].category_id == 7);
  CHECK(f.segments[2].is_thing);

  REQUIRE(f.segment_index.type() == CV_32S);
  REQUIRE(f.segment_index.size() == cv::Size(8, 6));
  const int expected_rows[6][2] = {{0, 0}, {0, 0}, {1, -1}, {1, -1}, {-1, -1}, {-1, -1}};
  for (int v = 0; v < 6; ++v)
    for (int u = 0; u < 8; ++u) {
      INFO("pixel " << u << "," << v);
      CHECK(f.segment_index.at<int>(v, u) == expected_rows[v][u < 4 ? 0 : 1]);
    }

  const std::string json_path = (dir / "4.json").string(), png_path = (dir / "4.png").string();
  REQUIRE(f.warnings.size() == 2);
  CHECK(f.warnings[0] == json_path + ": unknown category 99 (segment 300 is void)");
  CHECK(f.warnings[1] == png_path + ": segment id 131072 is not in the JSON (void)");
}

TEST_CASE("COCO panoptic: broken files") {
  const fs::path dir = fresh_dir("seg_panoptic_broken");
  const auto reader = make_panoptic_reader(dir, room_categories());
  const Intrinsics k = test_camera(8, 6);
  const cv::Mat ids = hand_built_ids();
  const std::string png = (dir / "0.png").string(), json = (dir / "0.json").string();

  CHECK(error_of([&] { reader->read(0, k, k); }) == png + ": file is missing");
  write_panoptic_frame(dir, 0, ids, "{\"segments_info\": [{\"id\": 7, ");
  CHECK_THAT(error_of([&] { reader->read(0, k, k); }),
             Catch::StartsWith(json + ": malformed JSON ("));
  write_text(json, "{\"segments\": []}");
  CHECK(error_of([&] { reader->read(0, k, k); }) == json + ": expected a \"segments_info\" array");
  fs::remove(json);
  CHECK(error_of([&] { reader->read(0, k, k); }) == json + ": segments JSON is missing");
  write_image(png, cv::Mat(6, 8, CV_16U, cv::Scalar(7)), false);
  write_text(json, kHandJson);
  CHECK(error_of([&] { reader->read(0, k, k); }) == png + ": COCO panoptic PNG must be 8-bit RGB");
  write_panoptic_frame(dir, 0, ids, kHandJson);
  truncate_file(png, fs::file_size(png) / 2);
  CHECK_THAT(error_of([&] { reader->read(0, k, k); }),
             Catch::StartsWith(png + ": cannot decode image"));

  const fs::path missing = dir / "no_such_dir";
  CHECK(error_of([&] { make_panoptic_reader(missing, room_categories()); }) ==
        missing.string() + ": segmentation directory does not exist");
}

TEST_CASE("COCO panoptic: a segment entry without integer ids is ignored with a warning") {
  const fs::path dir = fresh_dir("seg_panoptic_bad_entry");
  cv::Mat ids(6, 8, CV_32S, cv::Scalar(9));
  ids.row(0).setTo(kB);
  write_panoptic_frame(dir, 0, ids,
                       "{\"segments_info\": [{\"id\": \"nine\", \"category_id\": 5}, {\"id\": 7, "
                       "\"category_id\": 1}]}");
  const auto reader = make_panoptic_reader(dir, room_categories());
  const Intrinsics k = test_camera(8, 6);
  const SegmentationFrame f = reader->read(0, k, k);
  REQUIRE(f.segments.size() == 1);
  CHECK(f.segment_index.at<int>(0, 3) == 0);
  CHECK(f.segment_index.at<int>(3, 3) == -1);
  const std::string json = (dir / "0.json").string(), png = (dir / "0.png").string();
  REQUIRE(f.warnings.size() == 2);
  CHECK(f.warnings[0] == json + ": segment without an integer id (0..2^24-1) and category_id ignored");
  CHECK(f.warnings[1] == png + ": segment id 9 is not in the JSON (void)");
}

TEST_CASE("COCO panoptic: a label image at 2x resolution is mapped onto the depth grid") {
  // 16x12 PNG of 2x2 blocks, block (u, v) holds id 1 + u + 8 v, every id listed in order.
  const fs::path dir = fresh_dir("seg_panoptic_2x");
  cv::Mat ids(12, 16, CV_32S);
  std::string json = "{\"segments_info\": [";
  for (int v = 0; v < 12; ++v)
    for (int u = 0; u < 16; ++u) ids.at<int>(v, u) = 1 + u / 2 + 8 * (v / 2);
  for (int id = 1; id <= 48; ++id)
    json += (id > 1 ? ", " : "") + std::string("{\"id\": ") + std::to_string(id) +
            ", \"category_id\": 5}";
  write_panoptic_frame(dir, 0, ids, json + "]}");
  const auto reader = make_panoptic_reader(dir, room_categories());
  const Intrinsics kd = test_camera(8, 6);
  Intrinsics own = kd.scaled(2.0);
  own.width = own.height = 0;  // "given for the label image's own size"
  for (const Intrinsics& kl : {kd, kd.scaled(2.0), own}) {
    const SegmentationFrame f = reader->read(0, kd, kl);
    CHECK(f.warnings.empty());
    REQUIRE(f.segment_index.size() == cv::Size(8, 6));
    int wrong = 0;
    for (int v = 0; v < 6; ++v)
      for (int u = 0; u < 8; ++u) wrong += f.segment_index.at<int>(v, u) != u + 8 * v;
    CHECK(wrong == 0);
  }
}

TEST_CASE("labels_on_depth_grid: identity at the same size, nearest at half size, fill outside") {
  cv::Mat labels(3, 4, CV_32S);
  for (int v = 0; v < 3; ++v)
    for (int u = 0; u < 4; ++u) labels.at<int>(v, u) = 10 * v + u;
  const Intrinsics kd = test_camera(8, 6);
  const cv::Mat same = labels_on_depth_grid(labels, test_camera(4, 3), test_camera(4, 3), -1);
  CHECK(cv::countNonZero(same != labels) == 0);
  const cv::Mat half = labels_on_depth_grid(labels, kd, kd.scaled(0.5), -1);
  for (int v = 0; v < 6; ++v)
    for (int u = 0; u < 8; ++u) CHECK(half.at<int>(v, u) == 10 * (v / 2) + u / 2);
  // A label camera looking 2 label pixels further right: the last depth columns see nothing.
  Intrinsics shifted = kd.scaled(0.5);
  shifted.cx -= 2;
  const cv::Mat out = labels_on_depth_grid(labels, kd, shifted, -7);
  CHECK(out.at<int>(0, 4) == 0);   // label u = 2 - 2
  CHECK(out.at<int>(0, 3) == -7);  // label u = -1
  CHECK(out.at<int>(5, 7) == 21);
}

namespace {

const char* const kTableV2 =
    "id\traw_category\tcategory\tcount\tnyu40id\n"
    "1\twall\twall\t10\t1\n"
    "2\tfloor\tfloor\t10\t2\n"
    "3\toffice chair\tchair\t5\t5\n"
    "4\tdesk\ttable\t3\t7\n"
    "5\tpillow\tpillow\t2\t18\n";

// 8x6 label-filt / instance-filt pair (see the test for the rows).
std::pair<cv::Mat, cv::Mat> scannet_gt_images() {
  cv::Mat label(6, 8, CV_16U, cv::Scalar(0)), inst(6, 8, CV_8U, cv::Scalar(0));
  label.row(0).setTo(1);  // wall, two instance ids -> one stuff segment
  inst(cv::Rect(0, 0, 4, 1)).setTo(1);
  inst(cv::Rect(4, 0, 4, 1)).setTo(2);
  label.row(1).setTo(2);  // floor without instance ids
  label.row(2).setTo(3);  // two chairs
  inst(cv::Rect(0, 2, 4, 1)).setTo(3);
  inst(cv::Rect(4, 2, 4, 1)).setTo(4);
  label(cv::Rect(0, 3, 6, 1)).setTo(4);  // instance 5: 6 table pixels, 2 chair pixels
  label(cv::Rect(6, 3, 2, 1)).setTo(3);
  inst.row(3).setTo(5);
  label(cv::Rect(0, 4, 4, 1)).setTo(5);  // pillow: not a ScanNet-20 class, void silently
  inst(cv::Rect(0, 4, 4, 1)).setTo(6);
  label(cv::Rect(4, 4, 4, 1)).setTo(99);  // raw id not in the table: warning
  label(cv::Rect(4, 5, 4, 1)).setTo(3);   // chair pixels without an instance: void
  return {label, inst};
}

void check_scannet_gt(const SegmentationFrame& f) {
  REQUIRE(f.segment_index.size() == cv::Size(8, 6));
  auto at = [&](int u, int v) { return f.segment_index.at<int>(v, u); };
  REQUIRE(f.segments.size() == 5);
  const int wall = at(0, 0), floor = at(0, 1), chair_a = at(0, 2), chair_b = at(7, 2),
            table = at(0, 3);
  for (int u = 0; u < 8; ++u) {
    CHECK(at(u, 0) == wall);
    CHECK(at(u, 1) == floor);
    CHECK(at(u, 2) == (u < 4 ? chair_a : chair_b));
    CHECK(at(u, 3) == table);
    CHECK(at(u, 4) == -1);
    CHECK(at(u, 5) == -1);
  }
  const std::set<int> distinct{wall, floor, chair_a, chair_b, table};
  CHECK(distinct == std::set<int>{0, 1, 2, 3, 4});
  CHECK(f.segments[wall].category_id == 1);
  CHECK_FALSE(f.segments[wall].is_thing);
  CHECK(f.segments[floor].category_id == 2);
  CHECK_FALSE(f.segments[floor].is_thing);
  CHECK(f.segments[chair_a].category_id == 5);
  CHECK(f.segments[chair_a].is_thing);
  CHECK(f.segments[chair_b].category_id == 5);
  CHECK(f.segments[table].category_id == 7);  // the majority class of instance 5
  CHECK(f.segments[table].is_thing);
}

}  // namespace

TEST_CASE("ScanNet 2D ground truth: stuff per class, things per instance, unknown raw id") {
  const fs::path dir = fresh_dir("seg_scannet_gt");
  write_text(dir / "labels.tsv", kTableV2);
  const auto [label, inst] = scannet_gt_images();
  write_image(dir / "label-filt" / "3.png", label, false);
  write_image(dir / "instance-filt" / "3.png", inst, false);
  const auto reader =
      make_scannet_gt_reader(dir, read_label_table(dir / "labels.tsv"), CategorySet::scannet20());
  const Intrinsics k = test_camera(8, 6);
  const SegmentationFrame f = reader->read(3, k, k);
  check_scannet_gt(f);
  REQUIRE(f.warnings.size() == 1);
  CHECK(f.warnings[0] == (dir / "label-filt" / "3.png").string() +
                             ": raw id 99 is not in the label table (4 pixels void)");

  SECTION("label and instance images at 2x resolution") {
    cv::Mat label2, inst2;
    cv::resize(label, label2, {}, 2, 2, cv::INTER_NEAREST);
    cv::resize(inst, inst2, {}, 2, 2, cv::INTER_NEAREST);
    write_image(dir / "label-filt" / "5.png", label2, false);
    write_image(dir / "instance-filt" / "5.png", inst2, false);
    const SegmentationFrame f2 = reader->read(5, k, k);  // label_k given at the depth size
    check_scannet_gt(f2);
    REQUIRE(f2.warnings.size() == 1);
    CHECK_THAT(f2.warnings[0],
               Catch::EndsWith("raw id 99 is not in the label table (16 pixels void)"));
    const SegmentationFrame f3 = reader->read(5, k, k.scaled(2.0));
    CHECK(cv::countNonZero(f3.segment_index != f2.segment_index) == 0);
  }
  SECTION("broken inputs") {
    const std::string label7 = (dir / "label-filt" / "7.png").string();
    const std::string inst7 = (dir / "instance-filt" / "7.png").string();
    CHECK(error_of([&] { reader->read(7, k, k); }) == label7 + ": file is missing");
    write_image(label7, label, false);
    CHECK(error_of([&] { reader->read(7, k, k); }) == inst7 + ": file is missing");
    cv::Mat small;
    cv::resize(inst, small, {}, 0.5, 0.5, cv::INTER_NEAREST);
    write_image(inst7, small, false);
    CHECK(error_of([&] { reader->read(7, k, k); }) ==
          inst7 + ": instance image size differs from its label image");
    write_image(inst7, cv::Mat(6, 8, CV_8UC3, cv::Scalar(1, 1, 1)), false);
    CHECK(error_of([&] { reader->read(7, k, k); }) ==
          inst7 + ": instance image must be single-channel");
    const fs::path bare = fresh_dir("seg_scannet_gt_bare");
    CHECK(error_of([&] {
            make_scannet_gt_reader(bare, read_label_table(dir / "labels.tsv"),
                                   CategorySet::scannet20());
          }) ==
          (bare / "label-filt").string() + ": ScanNet 2D ground-truth directory does not exist");
  }
}

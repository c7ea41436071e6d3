#include "core/data/datasets.h"

#include <fstream>
#include <set>
#include <string>

#include "core/io/image.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::data {
namespace {

namespace fs = std::filesystem;

std::set<int> IdsIn(const cv::Mat& ids) {
  std::set<int> present;
  for (int i = 0; i < ids.rows * ids.cols; ++i) present.insert(ids.data[i]);
  return present;
}

TEST(DatasetsTest, RellisSampleLoadsWithItsRawIds) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<std::vector<Sample>> samples = ListRellis3d(data / "rellis3d");
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_EQ(samples->size(), 1u);
  const Sample& s = (*samples)[0];
  EXPECT_EQ(s.sequence, "00000");
  EXPECT_EQ(s.stem, "frame000104-1581624663_149");
  absl::StatusOr<cv::Mat> image = io::ReadImageFile(s.image);
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(image->size(), cv::Size(1920, 1200));
  absl::StatusOr<cv::Mat> raw = ReadLabelMap(s.label, Ontology::Rellis3d());
  ASSERT_TRUE(raw.ok()) << raw.status();
  EXPECT_EQ(IdsIn(*raw), (std::set<int>{3, 4, 7, 8, 9, 17, 18, 19, 31, 33}));
  // The official mapping to train ids: 3->1 4->2 7->5 8->6 9->7 17->11
  // 18->12 19->13 31->16 33->17.
  absl::StatusOr<cv::Mat> train = MapIds(*raw, Rellis3dRawToTrain());
  ASSERT_TRUE(train.ok());
  EXPECT_EQ(IdsIn(*train), (std::set<int>{1, 2, 5, 6, 7, 11, 12, 13, 16, 17}));
  EXPECT_EQ(ListRellis3d(data / "rellis3d", {"00004"}).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(DatasetsTest, RellisSplitFileParses) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  transeg::testing::ScopedTempDir dir;
  const fs::path lst = dir.path() / "test.lst";
  std::ofstream(lst)
      << "00000/pylon_camera_node/frame000104-1581624663_149.jpg "
         "00000/pylon_camera_node_label_id/frame000104-1581624663_149.png\r\n"
         "00001/pylon_camera_node/frame000000-1581791678_408.jpg "
         "00001/pylon_camera_node_label_id/frame000000-1581791678_408.png\n\n";
  absl::StatusOr<std::vector<Sample>> split =
      ReadRellis3dSplit(data / "rellis3d", lst);
  ASSERT_TRUE(split.ok()) << split.status();
  ASSERT_EQ(split->size(), 2u);
  EXPECT_EQ((*split)[1].sequence, "00001");
  EXPECT_EQ((*split)[0].stem, "frame000104-1581624663_149");
  EXPECT_TRUE(fs::exists((*split)[0].label));
  EXPECT_FALSE(fs::exists((*split)[1].image));  // named, not downloaded
  std::ofstream(lst) << "ok.jpg\n";
  absl::StatusOr<std::vector<Sample>> bad = ReadRellis3dSplit(data, lst);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(bad.status().message()).find(":1:"), std::string::npos);
}

TEST(DatasetsTest, RugdSamplesLoadWithColourmapIds) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<Ontology> colormap =
      ReadRugdColormap(data / "rugd/RUGD_annotation-colormap.txt");
  ASSERT_TRUE(colormap.ok()) << colormap.status();
  // The file's ontology is the built-in one.
  EXPECT_EQ(colormap->ToJson(), Ontology::Rugd().ToJson());
  absl::StatusOr<std::vector<Sample>> samples = ListRugd(data / "rugd");
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_EQ(samples->size(), 6u);
  std::set<std::string> sequences;
  for (const Sample& s : *samples) {
    sequences.insert(s.sequence);
    absl::StatusOr<cv::Mat> ids = ReadLabelMap(s.label, *colormap);
    ASSERT_TRUE(ids.ok()) << ids.status();
    EXPECT_EQ(ids->size(), cv::Size(688, 550)) << s.stem;
    for (int id : IdsIn(*ids)) EXPECT_LE(id, 24) << s.stem;
  }
  EXPECT_EQ(sequences,
            (std::set<std::string>{"creek", "park-1", "park-2", "trail-3",
                                   "trail-7", "village"}));
  absl::StatusOr<std::vector<Sample>> creek =
      ListRugd(data / "rugd", {"creek"});
  ASSERT_TRUE(creek.ok());
  ASSERT_EQ(creek->size(), 1u);
  EXPECT_EQ((*creek)[0].stem, "creek_00001");
}

TEST(DatasetsTest, RugdColormapRejectsMalformedLines) {
  transeg::testing::ScopedTempDir dir;
  const fs::path path = dir.path() / "colormap.txt";
  std::ofstream(path) << "0 void 0 0 0\n1 dirt 108 64\n";
  absl::StatusOr<Ontology> bad = ReadRugdColormap(path);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(bad.status().message()).find(":2:"), std::string::npos);
}

TEST(DatasetsTest, DavisLayoutAndImageSet) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<std::vector<std::string>> sequences =
      ListDavisSequences(data / "davis2016");
  ASSERT_TRUE(sequences.ok()) << sequences.status();
  EXPECT_EQ(*sequences,
            (std::vector<std::string>{"blackswan", "car-shadow", "cows"}));
  transeg::testing::ScopedTempDir dir;
  std::ofstream(dir.path() / "val.txt") << "blackswan\ncows\n";
  absl::StatusOr<std::vector<std::string>> set =
      ReadDavisImageSet(dir.path() / "val.txt");
  ASSERT_TRUE(set.ok());
  absl::StatusOr<std::vector<Sample>> samples =
      ListDavis(data / "davis2016", *set);
  ASSERT_TRUE(samples.ok()) << samples.status();
  EXPECT_EQ(samples->size(), 50u + 104u);
  EXPECT_EQ(samples->front().stem, "00000");
  EXPECT_FALSE(samples->front().label.empty());
  absl::StatusOr<cv::Mat> mask =
      ReadLabelMap(samples->front().label, Ontology::Davis());
  ASSERT_TRUE(mask.ok());
  EXPECT_EQ(IdsIn(*mask), (std::set<int>{0, 1}));
}

TEST(DatasetsTest, PlainFrameFolder) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<std::vector<Sample>> frames =
      ListFrameFolder(data / "davis2016/JPEGImages/480p/car-shadow",
                      data / "davis2016/osvos-results/car-shadow");
  ASSERT_TRUE(frames.ok()) << frames.status();
  ASSERT_EQ(frames->size(), 40u);
  EXPECT_EQ(frames->front().sequence, "car-shadow");
  EXPECT_EQ((*frames)[7].stem, "00007");
  EXPECT_FALSE((*frames)[7].label.empty());
  transeg::testing::ScopedTempDir empty;
  EXPECT_EQ(ListFrameFolder(empty.path()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ListFrameFolder(empty.path() / "nope").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace transeg::data

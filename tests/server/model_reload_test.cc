// Integration test of the model lifecycle on the real server: a background
// load keeps the segmentation service NOT_SERVING until the models are in,
// and a hot reload swaps a model's version under a running SegmentLive
// stream, whose results then name the new version; a corrupt version is
// refused and the stream keeps its version.
#include <fstream>
#include <string>

#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "client/rpc/client.h"
#include "core/io/file.h"
#include "core/store/sqlite_store.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/testing/sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

const fs::path kMiniVit = "tests/testdata/vit/mini_dino.safetensors";
constexpr char kSegmentation[] = "transeg.v1.SegmentationService";

std::string DavisFile(const fs::path& data, const char* folder, int index,
                      const char* extension) {
  char name[32];
  std::snprintf(name, sizeof(name), "%05d.%s", index, extension);
  absl::StatusOr<std::string> bytes =
      io::ReadFileBytes(data / "davis2016" / folder / "480p/blackswan" / name);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : std::string();
}

class ModelReloadTest : public ::testing::Test {
 protected:
  // Blackswan frames 0..4 with frame 0 annotated, written to the store
  // before the server opens it.
  void FillStore(const fs::path& data) {
    absl::StatusOr<std::unique_ptr<store::Store>> store =
        store::OpenSqliteStore({.data_dir = temp_.path() / "store"});
    ASSERT_TRUE(store.ok()) << store.status();
    for (int i = 0; i < 5; ++i) {
      store::FrameUpload frame;
      frame.sequence_id = "blackswan";
      frame.index = i;
      frame.encoded = DavisFile(data, "JPEGImages", i, "jpg");
      ASSERT_TRUE((*store)->PutFrame(frame).ok());
    }
    store::MaskUpload mask;
    mask.sequence_id = "blackswan";
    mask.index = 0;
    mask.png = DavisFile(data, "Annotations", 0, "png");
    mask.ontology = "davis";
    mask.author = "test";
    ASSERT_TRUE((*store)->PutMask(mask).ok());
  }

  void AddVersion(const std::string& version) {
    fs::create_directories(models_ / "mini" / version);
    fs::copy_file(kMiniVit, models_ / "mini" / version / "w.safetensors");
  }

  void Start() {
    ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.metrics_address = "";
    options.data_dir = temp_.path() / "store";
    options.model_dir = models_;
    options.load_models_in_background = true;
    options.before_model_load = [this](const fs::path&) {
      hold_load_.WaitForNotification();
    };
    absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    client_ = client::Client::Connect(server_->target());
    stub_ = v1::SegmentationService::NewStub(client_->channel());
  }

  // A failed assertion must not leave the server's loader waiting.
  void TearDown() override {
    if (!hold_load_.HasBeenNotified()) hold_load_.Notify();
  }

  grpc::Status Reload(v1::ModelList* list) {
    grpc::ClientContext context;
    return stub_->ReloadModels(&context, v1::ReloadModelsRequest(), list);
  }

  testing::ScopedTempDir temp_;
  const fs::path models_ = temp_.path() / "models";
  absl::Notification hold_load_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<client::Client> client_;
  std::unique_ptr<v1::SegmentationService::Stub> stub_;
};

TEST_F(ModelReloadTest, NotServingUntilLoadedThenHotSwapsUnderALiveStream) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  FillStore(data);
  AddVersion("1");
  Start();

  // The load is held: segmentation and the whole server are NOT_SERVING,
  // labelling serves, and the ViT is UNAVAILABLE (not unknown).
  EXPECT_FALSE(*client_->IsServing(kSegmentation));
  EXPECT_FALSE(*client_->IsServing(""));
  EXPECT_TRUE(*client_->IsServing("transeg.v1.LabellingService"));
  {
    grpc::ClientContext context;
    v1::ExtractFeaturesRequest request;
    request.set_image(DavisFile(data, "JPEGImages", 0, "jpg"));
    request.set_model("mini");
    v1::ExtractFeaturesResponse response;
    EXPECT_EQ(stub_->ExtractFeatures(&context, request, &response).error_code(),
              grpc::StatusCode::UNAVAILABLE);
    grpc::ClientContext list_context;
    v1::ModelList list;
    ASSERT_TRUE(
        stub_->ListModels(&list_context, v1::ListModelsRequest(), &list).ok());
    EXPECT_FALSE(list.loaded());
    // A descriptor source that needs a model, none named: the served
    // models are not known yet, so UNAVAILABLE, not "serves none".
    for (v1::DescriptorSource source :
         {v1::DESCRIPTOR_SOURCE_DEPTH, v1::DESCRIPTOR_SOURCE_VIT_CLS}) {
      auto labelling = v1::LabellingService::NewStub(client_->channel());
      grpc::ClientContext select_context;
      v1::SelectRequest select;
      select.add_sequence_ids("blackswan");
      select.set_budget_per_sequence(1);
      select.set_descriptor_source(source);
      auto reader = labelling->SelectFrames(&select_context, select);
      v1::Pick pick;
      EXPECT_FALSE(reader->Read(&pick));
      const grpc::Status status = reader->Finish();
      EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE)
          << v1::DescriptorSource_Name(source) << ": "
          << status.error_message();
      EXPECT_THAT(status.error_message(), HasSubstr("still loading"));
    }
  }
  hold_load_.Notify();
  const absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (!*client_->IsServing(kSegmentation) && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  ASSERT_TRUE(*client_->IsServing(kSegmentation));
  EXPECT_TRUE(*client_->IsServing(""));

  // A robot streams with model "mini" while the version changes.
  grpc::ClientContext live_context;
  auto stream = stub_->SegmentLive(&live_context);
  auto send = [&](int index) {
    v1::LiveFrame message;
    message.set_reference_sequence_id("blackswan");
    message.set_model("mini");
    message.mutable_frame()->set_sequence_id("robot");
    message.mutable_frame()->set_index(index);
    message.mutable_frame()->set_image(
        DavisFile(data, "JPEGImages", index, "jpg"));
    ASSERT_TRUE(stream->Write(message));
  };
  auto receive = [&]() {
    v1::FrameSegmentation reply;
    EXPECT_TRUE(stream->Read(&reply));
    return reply;
  };
  send(1);
  EXPECT_EQ(receive().model(), "mini@1");

  AddVersion("2");
  v1::ModelList list;
  ASSERT_TRUE(Reload(&list).ok());
  ASSERT_EQ(list.models_size(), 2);  // builtin, mini
  EXPECT_EQ(list.models(1).label(), "mini@2");
  EXPECT_TRUE(list.loaded());
  send(2);
  EXPECT_EQ(receive().model(), "mini@2");

  // A corrupt version 3 is refused; the stream keeps version 2.
  fs::create_directories(models_ / "mini" / "3");
  std::ofstream(models_ / "mini" / "3" / "w.safetensors") << "corrupt";
  const grpc::Status refused = Reload(&list);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(refused.error_message(), HasSubstr("mini/3/w.safetensors"));
  send(3);
  EXPECT_EQ(receive().model(), "mini@2");
  {
    grpc::ClientContext context;
    ASSERT_TRUE(
        stub_->ListModels(&context, v1::ListModelsRequest(), &list).ok());
    EXPECT_EQ(list.models(1).label(), "mini@2");
    EXPECT_EQ(list.models(1).refused_version(), "3");
    EXPECT_THAT(list.models(1).refused_reason(), HasSubstr("w.safetensors"));
  }
  stream->WritesDone();
  v1::FrameSegmentation extra;
  EXPECT_FALSE(stream->Read(&extra));
  EXPECT_TRUE(stream->Finish().ok());
}

}  // namespace
}  // namespace transeg::server

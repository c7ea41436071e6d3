// Crash safety (issue 8, docs/reliability.md): a real transeg-server process
// is SIGKILLed at random points while one client uploads a DAVIS sequence and
// another submits DAVIS masks, then restarted over the same data directory,
// for TRANSEG_CRASH_TRIALS trials (default 20) seeded by TRANSEG_CRASH_SEED
// (default: random; printed either way).
//
// What "acknowledged" means, from the store contract (PutFrame / PutMask
// return only once durable) and the reactors (each message is made durable
// before the next one is read):
//   - a frame is acknowledged once the client has seen it stored: listed by
//     GetFrames (metadata) before the kill, or in an upload whose stream
//     completed (the summary), or by a `transeg upload` that exited 0;
//   - a mask is acknowledged once its SubmitMasks stream completed with a
//     receipt. Masks of a stream cut by the kill are pending: each may or
//     may not be stored, but only whole.
// After every kill the store is opened directly (the server is dead) and
// must hold every acknowledged frame and mask byte for byte, hold nothing
// else but whole frames and masks the clients sent (digests verified on
// read), and each sequence's stored frames must be a prefix [0, n) of its
// upload order (each frame durable before the next is read). At the next
// start, `transeg upload --server` must resume the cut sequence to its end.
#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/io/frame_source.h"
#include "client/rpc/client.h"
#include "client/rpc/uploader.h"
#include "core/io/file.h"
#include "core/store/sqlite_store.h"
#include "core/util/sha256.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/crash/child_process.h"
#include "tests/testing/sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::crash {
namespace {

constexpr int kDefaultTrials = 20;
// Sequence the masks are submitted to (all of blackswan, uploaded before the
// first trial and never killed during its upload).
constexpr const char* kMaskSequence = "masked";
constexpr int kMasksPerStream = 5;

int64_t EnvInt(const char* name, int64_t fallback) {
  const char* value = std::getenv(name);
  return value != nullptr && *value != '\0' ? std::strtoll(value, nullptr, 10)
                                            : fallback;
}

// A DAVIS sequence as the client holds it: frame i is the i-th JPEG.
struct SourceSequence {
  std::string name;
  std::filesystem::path dir;
  std::vector<std::string> frames;
  std::vector<std::string> digests;
  int64_t size() const { return static_cast<int64_t>(frames.size()); }
};

SourceSequence LoadSource(const std::filesystem::path& data,
                          const std::string& name) {
  SourceSequence source;
  source.name = name;
  source.dir = data / "davis2016/JPEGImages/480p" / name;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(source.dir)) {
    if (entry.path().extension() == ".jpg") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  for (const std::filesystem::path& file : files) {
    absl::StatusOr<std::string> bytes = io::ReadFileBytes(file);
    EXPECT_TRUE(bytes.ok()) << bytes.status();
    source.digests.push_back(Sha256Hex(*bytes));
    source.frames.push_back(*std::move(bytes));
  }
  return source;
}

// What the clients know about one uploaded sequence.
struct SequenceLedger {
  const SourceSequence* source = nullptr;
  // Index -> digest of every acknowledged frame.
  std::map<int64_t, std::string> acknowledged;
  // Every frame was acknowledged (an upload completed).
  bool complete = false;
};

void AcknowledgeAll(SequenceLedger* ledger) {
  for (int64_t i = 0; i < ledger->source->size(); ++i) {
    ledger->acknowledged[i] = ledger->source->digests[i];
  }
  ledger->complete = true;
}

// One version of a frame's mask.
struct MaskVersion {
  std::string png;
  std::string annotator;
  bool operator==(const MaskVersion&) const = default;
};

struct MaskLedger {
  // Index -> the mask last acknowledged (or found stored after a crash).
  std::map<int64_t, MaskVersion> acknowledged;
  // Index -> versions sent after it on a stream that was cut.
  std::map<int64_t, std::vector<MaskVersion>> pending;
  int64_t streams_acknowledged = 0;
  // Masks of cut streams that a crash left stored (whole, as checked).
  int64_t pending_found_stored = 0;
};

// Submits batches of kMasksPerStream masks, each batch on its own stream,
// until a stream fails (the server was killed). `versions[i]` are the two
// masks frame i can get (DAVIS annotation, OSVOS result); the annotator
// names the trial, so every trial replaces what the previous one stored.
void SubmitMasksUntilCut(v1::LabellingService::Stub& stub, uint64_t seed,
                         int trial,
                         const std::vector<std::vector<std::string>>& versions,
                         MaskLedger* ledger) {
  std::mt19937_64 rng(seed);
  std::vector<int64_t> indices(versions.size());
  std::iota(indices.begin(), indices.end(), 0);
  for (int stream = 0; stream < 100000; ++stream) {
    std::shuffle(indices.begin(), indices.end(), rng);
    std::vector<std::pair<int64_t, MaskVersion>> batch;
    for (int k = 0; k < kMasksPerStream; ++k) {
      const int64_t index = indices[k];
      batch.push_back({index,
                       {versions[index][rng() % 2],
                        absl::StrCat("trial-", trial, "-", stream % 2)}});
    }
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(30));
    v1::MaskReceipt receipt;
    std::unique_ptr<grpc::ClientWriter<v1::Mask>> writer =
        stub.SubmitMasks(&context, &receipt);
    for (const auto& [index, version] : batch) {
      v1::Mask mask;
      mask.set_sequence_id(kMaskSequence);
      mask.set_index(index);
      mask.set_ontology("davis");
      mask.set_annotator(version.annotator);
      mask.mutable_labels()->set_width(854);
      mask.mutable_labels()->set_height(480);
      mask.mutable_labels()->set_png(version.png);
      if (!writer->Write(mask)) break;
    }
    writer->WritesDone();
    const grpc::Status status = writer->Finish();
    if (status.ok()) {
      for (const auto& [index, version] : batch) {
        ledger->acknowledged[index] = version;
        ledger->pending.erase(index);
      }
      ++ledger->streams_acknowledged;
      continue;
    }
    for (const auto& [index, version] : batch) {
      ledger->pending[index].push_back(version);
    }
    return;
  }
}

// Opens the store of the dead server and checks every ledger against it
// (the contract in the file comment); `read_bytes` names the sequences whose
// frame bytes are read back (the others' digests are compared). Afterwards
// what is stored counts as acknowledged: it survived a crash.
void VerifyStore(const std::filesystem::path& data_dir,
                 std::map<std::string, SequenceLedger>& sequences,
                 const std::vector<std::string>& read_bytes,
                 MaskLedger& masks) {
  absl::StatusOr<std::unique_ptr<store::Store>> opened =
      store::OpenSqliteStore({.data_dir = data_dir});
  ASSERT_TRUE(opened.ok()) << opened.status();
  store::Store& store = **opened;
  for (auto& [name, ledger] : sequences) {
    absl::StatusOr<std::vector<store::FrameRecord>> records =
        store.ListFrames(name, 0, std::numeric_limits<int64_t>::max());
    if (absl::IsNotFound(records.status())) {
      EXPECT_TRUE(ledger.acknowledged.empty())
          << name << ": acknowledged frames, but the sequence is gone";
      continue;
    }
    ASSERT_TRUE(records.ok()) << records.status();
    const bool read = std::find(read_bytes.begin(), read_bytes.end(), name) !=
                      read_bytes.end();
    for (size_t k = 0; k < records->size(); ++k) {
      const store::FrameRecord& record = (*records)[k];
      ASSERT_EQ(record.index, static_cast<int64_t>(k))
          << name << ": stored frames are not a prefix of the upload order";
      ASSERT_LT(record.index, ledger.source->size()) << name;
      EXPECT_EQ(record.sha256, ledger.source->digests[k])
          << name << "/" << k << " is not the frame the client sent";
      if (read) {
        absl::StatusOr<std::string> bytes = store.ReadFrame(name, record.index);
        ASSERT_TRUE(bytes.ok()) << name << "/" << k << ": " << bytes.status();
        EXPECT_TRUE(*bytes == ledger.source->frames[k])
            << name << "/" << k << " differs from the sent bytes";
      }
    }
    for (const auto& [index, digest] : ledger.acknowledged) {
      EXPECT_LT(index, static_cast<int64_t>(records->size()))
          << name << "/" << index << " was acknowledged but is not stored";
    }
    if (ledger.complete) {
      EXPECT_EQ(static_cast<int64_t>(records->size()), ledger.source->size())
          << name << " was complete";
    }
    for (const store::FrameRecord& record : *records) {
      ledger.acknowledged[record.index] = record.sha256;
    }
  }

  absl::StatusOr<std::vector<store::MaskRecord>> stored =
      store.ListMasks(kMaskSequence, store::MaskKind::kAnnotation);
  ASSERT_TRUE(stored.ok()) << stored.status();
  std::map<int64_t, MaskVersion> found;
  for (const store::MaskRecord& record : *stored) {
    absl::StatusOr<std::string> png = store.ReadMask(
        kMaskSequence, record.index, store::MaskKind::kAnnotation);
    ASSERT_TRUE(png.ok()) << "mask " << record.index << ": " << png.status();
    found[record.index] = {*std::move(png), record.author};
  }
  std::vector<int64_t> indices;
  for (const auto& [index, version] : masks.acknowledged)
    indices.push_back(index);
  for (const auto& [index, versions] : masks.pending) indices.push_back(index);
  for (const auto& [index, version] : found) indices.push_back(index);
  std::sort(indices.begin(), indices.end());
  indices.erase(std::unique(indices.begin(), indices.end()), indices.end());
  for (int64_t index : indices) {
    std::vector<MaskVersion> allowed = masks.pending[index];
    auto acked = masks.acknowledged.find(index);
    if (acked != masks.acknowledged.end()) allowed.push_back(acked->second);
    auto it = found.find(index);
    if (it == found.end()) {
      EXPECT_EQ(acked, masks.acknowledged.end())
          << "mask " << index << " was acknowledged but is not stored";
      continue;
    }
    EXPECT_NE(std::find(allowed.begin(), allowed.end(), it->second),
              allowed.end())
        << "mask " << index << " (by " << it->second.annotator
        << ") is neither the acknowledged one nor one sent after it";
    if (acked == masks.acknowledged.end() || !(acked->second == it->second)) {
      ++masks.pending_found_stored;
    }
  }
  masks.acknowledged = found;
  masks.pending.clear();
}

class CrashTest : public ::testing::Test {
 protected:
  ServerProcess::Options ServerOptions() const {
    return {.binary = TRANSEG_SERVER_BINARY,
            .data_dir = work_.path() / "store",
            .socket = work_.path() / "server.sock",
            .log = work_.path() / "server.log"};
  }

  // Runs `transeg upload DIR --sequence NAME --server TARGET` and returns its
  // exit status.
  absl::StatusOr<int> CliUpload(const ServerProcess& server,
                                const SourceSequence& source,
                                const std::string& sequence) {
    return RunToCompletion(
        {TRANSEG_CLI_BINARY, "upload", source.dir.string(), "--sequence",
         sequence, "--server", server.target(), "--no-progress"},
        work_.path() / "cli.log", absl::Seconds(60));
  }

  std::string Log(const std::string& name) const {
    absl::StatusOr<std::string> text = io::ReadFileBytes(work_.path() / name);
    if (!text.ok()) return text.status().ToString();
    return text->size() > 4000 ? text->substr(text->size() - 4000) : *text;
  }

  testing::ScopedTempDir work_;
};

TEST_F(CrashTest, KilledServerKeepsEveryAcknowledgedFrameAndMask) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const uint64_t seed = static_cast<uint64_t>(EnvInt(
      "TRANSEG_CRASH_SEED", static_cast<int64_t>(std::random_device()())));
  const int trials =
      static_cast<int>(EnvInt("TRANSEG_CRASH_TRIALS", kDefaultTrials));
  std::printf("crash test: seed %llu (TRANSEG_CRASH_SEED), %d trials\n",
              static_cast<unsigned long long>(seed), trials);
  std::mt19937_64 rng(seed);

  const std::vector<SourceSequence> sources = {LoadSource(data, "blackswan"),
                                               LoadSource(data, "car-shadow"),
                                               LoadSource(data, "cows")};
  std::vector<std::vector<std::string>> mask_versions;
  for (int64_t i = 0; i < sources[0].size(); ++i) {
    const std::string file = absl::StrFormat("%05d.png", i);
    absl::StatusOr<std::string> annotation =
        io::ReadFileBytes(data / "davis2016/Annotations/480p/blackswan" / file);
    absl::StatusOr<std::string> osvos =
        io::ReadFileBytes(data / "davis2016/osvos-results/blackswan" / file);
    ASSERT_TRUE(annotation.ok() && osvos.ok()) << file;
    mask_versions.push_back({*annotation, *osvos});
  }

  std::map<std::string, SequenceLedger> sequences;
  MaskLedger masks;
  {
    absl::StatusOr<std::unique_ptr<ServerProcess>> server =
        ServerProcess::Start(ServerOptions());
    ASSERT_TRUE(server.ok()) << server.status() << "\n" << Log("server.log");
    absl::StatusOr<int> cli = CliUpload(**server, sources[0], kMaskSequence);
    ASSERT_TRUE(cli.ok() && *cli == 0) << Log("cli.log");
    sequences[kMaskSequence].source = &sources[0];
    AcknowledgeAll(&sequences[kMaskSequence]);
  }

  int uploads_cut = 0;
  std::string previous;  // the sequence the previous trial cut
  for (int trial = 0; trial < trials; ++trial) {
    SCOPED_TRACE(absl::StrCat("trial ", trial, " of seed ", seed));
    absl::StatusOr<std::unique_ptr<ServerProcess>> started =
        ServerProcess::Start(ServerOptions());
    ASSERT_TRUE(started.ok()) << started.status() << "\n" << Log("server.log");
    ServerProcess& server = **started;

    // The robot's re-run after the crash completes the cut upload.
    if (!previous.empty()) {
      SequenceLedger& ledger = sequences[previous];
      absl::StatusOr<int> cli = CliUpload(server, *ledger.source, previous);
      ASSERT_TRUE(cli.ok() && *cli == 0)
          << (cli.ok() ? absl::StrCat("exit ", *cli) : cli.status().ToString())
          << "\n"
          << Log("cli.log");
      AcknowledgeAll(&ledger);
    }

    const SourceSequence& source = sources[trial % sources.size()];
    const std::string name = absl::StrCat(source.name, "-", trial);
    SequenceLedger& ledger = sequences[name];
    ledger.source = &source;
    // Kill once this many frames are seen stored, plus a jitter, so that
    // kills land at any point of a frame's write (blob, fsync, commit).
    const int64_t kill_after =
        std::uniform_int_distribution<int64_t>(1, source.size() - 1)(rng);
    const int jitter_us = std::uniform_int_distribution<int>(0, 15000)(rng);
    const uint64_t mask_seed = rng();

    std::unique_ptr<client::Client> client =
        client::Client::Connect(server.target());
    std::unique_ptr<v1::LabellingService::Stub> stub =
        v1::LabellingService::NewStub(client->channel());
    std::atomic<bool> upload_done{false};
    absl::Status upload_status;
    std::thread uploader([&] {
      absl::StatusOr<std::unique_ptr<client::FrameSource>> frames =
          client::OpenFrameSource(source.dir);
      if (frames.ok()) {
        client::UploadOptions options;
        options.sequence_id = name;
        options.show_progress = false;
        upload_status =
            client::UploadFrames(*client, **frames, options).status();
      } else {
        upload_status = frames.status();
      }
      upload_done = true;
    });
    std::thread annotator([&] {
      SubmitMasksUntilCut(*stub, mask_seed, trial, mask_versions, &masks);
    });

    v1::GetFramesRequest request;
    request.set_sequence_id(name);
    request.set_metadata_only(true);
    int64_t seen = 0;
    while (seen < kill_after && !upload_done) {
      std::map<int64_t, std::string> listed;
      if (client
              ->GetFrames(request,
                          [&](v1::Frame& frame) {
                            listed[frame.index()] = frame.sha256();
                            return true;
                          })
              .ok()) {
        for (const auto& [index, digest] : listed) {
          ledger.acknowledged[index] = digest;
        }
        seen = static_cast<int64_t>(listed.size());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    std::this_thread::sleep_for(std::chrono::microseconds(jitter_us));
    server.Kill();
    uploader.join();
    annotator.join();
    if (upload_status.ok()) {
      AcknowledgeAll(&ledger);
    } else {
      ++uploads_cut;
    }
    std::printf(
        "trial %2d: %s killed %d us after %lld of %lld frames were listed "
        "(upload: %s); masks: %lld streams acknowledged, %zu pending\n",
        trial, name.c_str(), jitter_us, static_cast<long long>(seen),
        static_cast<long long>(source.size()),
        upload_status.ok() ? "complete" : "cut",
        static_cast<long long>(masks.streams_acknowledged),
        masks.pending.size());

    VerifyStore(ServerOptions().data_dir, sequences,
                {name, previous, kMaskSequence}, masks);
    if (HasFatalFailure()) return;
    previous = upload_status.ok() ? "" : name;
  }

  // The last cut upload resumes too, and a graceful stop leaves everything
  // readable through the server byte for byte.
  absl::StatusOr<std::unique_ptr<ServerProcess>> server =
      ServerProcess::Start(ServerOptions());
  ASSERT_TRUE(server.ok()) << server.status() << "\n" << Log("server.log");
  if (!previous.empty()) {
    absl::StatusOr<int> cli =
        CliUpload(**server, *sequences[previous].source, previous);
    ASSERT_TRUE(cli.ok() && *cli == 0) << Log("cli.log");
    AcknowledgeAll(&sequences[previous]);
  }
  std::unique_ptr<client::Client> client =
      client::Client::Connect((*server)->target());
  for (const auto& [name, ledger] : sequences) {
    v1::GetFramesRequest request;
    request.set_sequence_id(name);
    int64_t next = 0;
    absl::Status streamed = client->GetFrames(request, [&](v1::Frame& frame) {
      EXPECT_EQ(frame.index(), next);
      EXPECT_TRUE(frame.image() == ledger.source->frames[next])
          << name << "/" << next;
      ++next;
      return true;
    });
    EXPECT_TRUE(streamed.ok()) << name << ": " << streamed;
    EXPECT_EQ(next, ledger.source->size()) << name << " is not complete";
  }
  client.reset();
  absl::StatusOr<int> stopped = (*server)->Terminate(absl::Seconds(20));
  ASSERT_TRUE(stopped.ok()) << stopped.status();
  EXPECT_EQ(*stopped, 0) << Log("server.log");

  // The kills must have cut uploads in flight, or the test proved little.
  // (Every kill cuts a mask stream: the annotator submits until it fails.)
  std::printf(
      "crash test: %d of %d uploads cut; %lld mask streams acknowledged, %lld "
      "masks of cut streams found stored whole\n",
      uploads_cut, trials, static_cast<long long>(masks.streams_acknowledged),
      static_cast<long long>(masks.pending_found_stored));
  EXPECT_GE(uploads_cut, trials / 2);
}

}  // namespace
}  // namespace transeg::crash

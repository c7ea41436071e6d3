// Issue 16: transeg-server replicas over one PostgreSQL and one S3 bucket,
// against one replica, on this machine. Every server is real and started
// here: PostgreSQL 15 (tests/testing/postgres_server.h, fsync on), OpenStack
// Swift with s3api (tests/testing/swift_server.h), and the replicas as
// transeg-server child processes on unix sockets (tests/crash/
// child_process.h), as tests/crash/replicas_test.cc starts them. Each
// measured run gets a fresh database, key prefix and replicas; starting them
// and uploading a job's input are not timed.
//
// BM_Upload16/<store>/<replicas>: 16 robots at once (16 client threads,
//   each its own Client and its own new sequence of 40 64x48 noise JPEGs in
//   one UploadSequence call), spread round-robin over the replicas, started
//   with --job_workers=0 (nothing but the uploads runs). Reported:
//   frames_per_s (640 frames / wall), and the CPU seconds each kind of
//   process spent in the run (cpu_replicas_s, cpu_postgres_s,
//   cpu_object_store_s, cpu_clients_s: this program's robots), their sum
//   over the wall time (cores_used: 2 would be both cores of this machine
//   all the time) and the store's share of it (store_cpu_share: PostgreSQL
//   + object store).
//   <store> is postgres_s3, postgres_files (PostgreSQL with --blobs=file:,
//   the object store's cost), or sqlite (the embedded server, 1 replica).
// BM_StoreUpload16/<store>: the same 16 x 40 frames written by 16 threads
//   straight into one Store in this process: the store's own rate, without
//   gRPC or a replica.
// BM_Propagate/<replicas>/<jobs>: `jobs` Propagate calls of as many
//   sequences (each DAVIS blackswan frames 0-39 with the annotation of
//   frame 0, builtin extractor, forward), all submitted at once through
//   replica r1; each replica runs --job_workers=1. Reported: wall time (all
//   jobs done), frames_per_s, job_s_mean / job_s_max (submit to last
//   result, per call), replicas_used (distinct owners of the jobs in the
//   `jobs` table) and the CPU split as above. Each job's owner is printed.
// Every benchmark also reports machine_busy: the share of the machine's CPU
// time (all cores, every process, other users' included, from /proc/stat)
// that was busy during the run, and load_avg, the 1-minute load average
// at its end: the machine is shared.
//
// Run from the repository root (sample data at ../shared/data or
// $TRANSEG_SAMPLE_DATA), e.g.
//   build/tests/bench/replicas_bench --benchmark_repetitions=3
//       --benchmark_report_aggregates_only=true
// Without PostgreSQL or Swift installed it says so and exits 77.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <latch>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "benchmark/benchmark.h"
#include "client/rpc/client.h"
#include "core/io/file.h"
#include "core/store/file_blob_store.h"
#include "core/store/postgres_connection.h"
#include "core/store/postgres_store.h"
#include "core/store/s3_blob_store.h"
#include "core/store/sqlite_store.h"
#include "core/util/status_macros.h"
#include "core/util/temp_dir.h"
#include "tests/bench/bench_sample_data.h"
#include "tests/bench/process_cpu.h"
#include "tests/crash/child_process.h"
#include "tests/testing/postgres_server.h"
#include "tests/testing/swift_server.h"
#include "tests/testing/test_images.h"

namespace transeg::bench {
namespace {

namespace fs = std::filesystem;

constexpr char kBucket[] = "transeg-replicas-bench";
constexpr int kRobots = 16;
constexpr int kRobotFrames = 40;
constexpr int kJobFrames = 40;

enum class StoreKind { kSqlite, kPostgresFiles, kPostgresS3 };

const char* StoreName(StoreKind kind) {
  switch (kind) {
    case StoreKind::kSqlite:
      return "sqlite";
    case StoreKind::kPostgresFiles:
      return "postgres_files";
    case StoreKind::kPostgresS3:
      return "postgres_s3";
  }
  return "?";
}

// The servers every run shares, started by main() on the main thread (the
// postmaster and Swift die with the thread that started them).
struct SharedServers {
  testing::PostgresServer* postgres = nullptr;
  std::unique_ptr<TempDir> swift_dir;
  std::unique_ptr<testing::SwiftServer> swift;
};
SharedServers* servers = nullptr;

store::S3Options S3(const std::string& prefix) {
  store::S3Options options;
  options.endpoint = servers->swift->endpoint();
  options.bucket = kBucket;
  options.region = testing::SwiftServer::kRegion;
  options.access_key_id = testing::SwiftServer::kAccessKeyId;
  options.secret_access_key = testing::SwiftServer::kSecretAccessKey;
  options.key_prefix = prefix;
  return options;
}

// A key prefix no earlier run has used.
std::string NewPrefix() {
  static std::atomic<int> next{0};
  return absl::StrCat("run", next.fetch_add(1), "/");
}

// Replicas over a fresh database (or, for SQLite, one embedded server).
class Cluster {
 public:
  // Starts `replicas` servers r1..rN, each running `job_workers` jobs.
  // Errors: the database's, or the replica's start failure with its log.
  static absl::StatusOr<std::unique_ptr<Cluster>> Start(StoreKind kind,
                                                        int replicas,
                                                        int job_workers) {
    std::unique_ptr<Cluster> cluster(new Cluster());
    TRANSEG_ASSIGN_OR_RETURN(cluster->dir_,
                             TempDir::Create("transeg_replicas_bench_"));
    std::vector<std::string> flags;
    std::vector<std::string> environment;
    if (kind != StoreKind::kSqlite) {
      TRANSEG_ASSIGN_OR_RETURN(cluster->conninfo_,
                               servers->postgres->CreateDatabase());
      // The password goes through PGPASSWORD, as a deployment passes it.
      flags.push_back(absl::StrCat(
          "--store=",
          absl::StrReplaceAll(
              cluster->conninfo_,
              {{absl::StrCat(":", servers->postgres->password(), "@"), "@"}})));
      environment.push_back(
          absl::StrCat("PGPASSWORD=", servers->postgres->password()));
      if (kind == StoreKind::kPostgresS3) {
        flags.push_back(
            absl::StrCat("--blobs=s3://", kBucket, "/", NewPrefix()));
        flags.push_back(
            absl::StrCat("--s3_endpoint=", servers->swift->endpoint()));
        flags.push_back(
            absl::StrCat("--s3_region=", testing::SwiftServer::kRegion));
        environment.push_back(absl::StrCat("AWS_ACCESS_KEY_ID=",
                                           testing::SwiftServer::kAccessKeyId));
        environment.push_back(absl::StrCat(
            "AWS_SECRET_ACCESS_KEY=", testing::SwiftServer::kSecretAccessKey));
      } else {
        flags.push_back(absl::StrCat(
            "--blobs=file:", (cluster->dir_->path() / "blobs").string()));
      }
    }
    flags.push_back(absl::StrCat("--job_workers=", job_workers));
    flags.push_back("--shutdown_grace_seconds=2");
    for (int r = 1; r <= replicas; ++r) {
      const std::string name = absl::StrCat("r", r);
      crash::ServerProcess::Options options;
      options.binary = TRANSEG_SERVER_BINARY;
      options.data_dir = cluster->dir_->path() / name / "data";
      options.socket = cluster->dir_->path() / (name + ".sock");
      options.log = cluster->dir_->path() / (name + ".log");
      options.services = "labelling,segmentation";
      options.start_timeout = absl::Seconds(60);
      options.flags = flags;
      options.flags.push_back(absl::StrCat("--replica_id=", name));
      options.environment = environment;
      absl::StatusOr<std::unique_ptr<crash::ServerProcess>> server =
          crash::ServerProcess::Start(options);
      if (!server.ok()) {
        absl::StatusOr<std::string> log = io::ReadFileBytes(options.log);
        return absl::Status(server.status().code(),
                            absl::StrCat(server.status().message(), "\n",
                                         log.ok() ? *log : ""));
      }
      cluster->replicas_.push_back(*std::move(server));
    }
    return cluster;
  }

  int size() const { return static_cast<int>(replicas_.size()); }
  std::string target(int i) const { return replicas_[i]->target(); }
  // The database's conninfo (with its password); "" for SQLite.
  const std::string& conninfo() const { return conninfo_; }

  // job id -> (owner, attempts), from the `jobs` table.
  absl::StatusOr<std::map<std::string, std::pair<std::string, int64_t>>>
  JobOwners() const {
    TRANSEG_ASSIGN_OR_RETURN(store::PgConninfo info,
                             store::PgConninfo::Parse(conninfo_));
    TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<store::PgConnection> conn,
                             store::PgConnection::Open(info, 10));
    TRANSEG_ASSIGN_OR_RETURN(
        store::PgResult r, conn->Exec("SELECT id, owner, attempts FROM jobs"));
    std::map<std::string, std::pair<std::string, int64_t>> owners;
    for (int i = 0; i < r.rows(); ++i) {
      owners[r.Text(i, 0)] = {r.Text(i, 1), r.Int(i, 2)};
    }
    return owners;
  }

 private:
  Cluster() = default;

  // Members go in reverse: the replicas are killed before their directory
  // goes.
  std::unique_ptr<TempDir> dir_;
  std::string conninfo_;
  std::vector<std::unique_ptr<crash::ServerProcess>> replicas_;
};

v1::Frame MakeFrame(const std::string& sequence, int64_t index,
                    std::string image) {
  v1::Frame frame;
  frame.set_sequence_id(sequence);
  frame.set_index(index);
  frame.set_image(std::move(image));
  return frame;
}

// Robot r's frames: 64x48 noise JPEGs, distinct across robots.
const std::vector<std::vector<std::string>>& RobotFrames() {
  static const std::vector<std::vector<std::string>> frames = [] {
    std::vector<std::vector<std::string>> f(kRobots);
    for (int r = 0; r < kRobots; ++r) {
      for (int i = 0; i < kRobotFrames; ++i) {
        f[r].push_back(testing::NoiseJpeg(64, 48, r * kRobotFrames + i));
      }
    }
    return f;
  }();
  return frames;
}

// What one measured run used: wall time and CPU by kind of process.
struct RunCost {
  double wall_s = 0;
  ChildCpu servers;
  double clients_s = 0;  // this process: the robots and their gRPC threads
  MachineCpu machine;    // every process on the machine, others' included
};

// Measures one run: construct at the start, Stop at the end.
class RunMeter {
 public:
  RunMeter()
      : servers_(ReadChildCpu()),
        self_(SelfCpuSeconds()),
        machine_(ReadMachineCpu()),
        begin_(absl::Now()) {}

  RunCost Stop() const {
    RunCost run;
    run.wall_s = absl::ToDoubleSeconds(absl::Now() - begin_);
    run.servers = ReadChildCpu() - servers_;
    run.clients_s = SelfCpuSeconds() - self_;
    const MachineCpu machine = ReadMachineCpu();
    run.machine = {machine.busy - machine_.busy, machine.all - machine_.all};
    return run;
  }

 private:
  const ChildCpu servers_;
  const double self_;
  const MachineCpu machine_;
  const absl::Time begin_;
};

// Adds the CPU counters of `runs` (sums over the runs) to `state`.
void ReportCpu(benchmark::State& state, const std::vector<RunCost>& runs) {
  RunCost sum;
  for (const RunCost& run : runs) {
    sum.wall_s += run.wall_s;
    sum.servers.postgres += run.servers.postgres;
    sum.servers.object_store += run.servers.object_store;
    sum.servers.replicas += run.servers.replicas;
    sum.servers.other += run.servers.other;
    sum.clients_s += run.clients_s;
    sum.machine.busy += run.machine.busy;
    sum.machine.all += run.machine.all;
  }
  const double n = static_cast<double>(std::max<size_t>(runs.size(), 1));
  const double total = sum.servers.total() + sum.clients_s;
  state.counters["cpu_replicas_s"] = sum.servers.replicas / n;
  state.counters["cpu_postgres_s"] = sum.servers.postgres / n;
  state.counters["cpu_object_store_s"] = sum.servers.object_store / n;
  state.counters["cpu_clients_s"] = sum.clients_s / n;
  state.counters["cores_used"] = sum.wall_s > 0 ? total / sum.wall_s : 0;
  state.counters["store_cpu_share"] =
      total > 0 ? (sum.servers.postgres + sum.servers.object_store) / total : 0;
  state.counters["machine_busy"] =
      sum.machine.all > 0 ? sum.machine.busy / sum.machine.all : 0;
  state.counters["load_avg"] = LoadAverage1();
}

// Runs `robot` for robots 0..kRobots-1 on threads of their own, released
// together and timed as one run. Returns the run, or the first robot's
// error.
absl::StatusOr<RunCost> RunRobots(
    const std::function<absl::Status(int robot)>& robot) {
  std::latch start(kRobots + 1);
  std::vector<absl::Status> results(kRobots);
  std::vector<std::thread> robots;
  for (int r = 0; r < kRobots; ++r) {
    robots.emplace_back([&, r] {
      start.arrive_and_wait();
      results[r] = robot(r);
    });
  }
  const RunMeter meter;
  start.arrive_and_wait();
  for (std::thread& t : robots) t.join();
  const RunCost run = meter.Stop();
  for (const absl::Status& result : results) {
    if (!result.ok()) return result;
  }
  return run;
}

// Frames per second over `runs` of the 16 robots, and where the CPU went.
void ReportRobotRuns(benchmark::State& state,
                     const std::vector<RunCost>& runs) {
  double wall = 0;
  for (const RunCost& run : runs) wall += run.wall_s;
  state.counters["frames_per_s"] =
      static_cast<double>(runs.size()) * kRobots * kRobotFrames / wall;
  ReportCpu(state, runs);
}

// 16 robots upload at once, robot r through replica r % size.
void BM_Upload16(benchmark::State& state, StoreKind kind, int replicas) {
  std::vector<RunCost> runs;
  for (auto _ : state) {
    absl::StatusOr<std::unique_ptr<Cluster>> cluster =
        Cluster::Start(kind, replicas, /*job_workers=*/0);
    if (!cluster.ok()) {
      state.SkipWithError(cluster.status().ToString().c_str());
      return;
    }
    std::vector<std::unique_ptr<client::Client>> clients;
    for (int r = 0; r < kRobots; ++r) {
      clients.push_back(
          client::Client::Connect((*cluster)->target(r % replicas)));
      // Connected before the clock starts.
      (void)clients.back()->GetSequence("no-such-sequence");
    }
    absl::StatusOr<RunCost> run = RunRobots([&](int r) -> absl::Status {
      const std::string sequence = absl::StrCat("robot-", r);
      std::unique_ptr<client::Client::UploadStream> upload =
          clients[r]->StartUpload();
      for (int i = 0; i < kRobotFrames; ++i) {
        if (!upload->Write(MakeFrame(sequence, i, RobotFrames()[r][i]))) {
          break;
        }
      }
      absl::StatusOr<v1::UploadSummary> summary = upload->Finish();
      return !summary.ok() ? summary.status()
             : summary->frames_stored() != kRobotFrames
                 ? absl::InternalError(absl::StrCat("robot ", r, " stored ",
                                                    summary->frames_stored(),
                                                    " frames"))
                 : absl::OkStatus();
    });
    if (!run.ok()) {
      state.SkipWithError(run.status().ToString().c_str());
      return;
    }
    state.SetIterationTime(run->wall_s);
    runs.push_back(*run);
  }
  ReportRobotRuns(state, runs);
}

// The same frames written straight into one Store by 16 threads.
void BM_StoreUpload16(benchmark::State& state, StoreKind kind) {
  std::vector<RunCost> runs;
  for (auto _ : state) {
    absl::StatusOr<std::unique_ptr<TempDir>> dir =
        TempDir::Create("transeg_replicas_bench_store_");
    if (!dir.ok()) {
      state.SkipWithError(dir.status().ToString().c_str());
      return;
    }
    absl::StatusOr<std::unique_ptr<store::Store>> opened;
    if (kind == StoreKind::kSqlite) {
      opened = store::OpenSqliteStore({.data_dir = (*dir)->path()});
    } else {
      absl::StatusOr<std::string> db = servers->postgres->CreateDatabase();
      std::shared_ptr<store::BlobStore> blobs;
      absl::Status status = db.status();
      if (status.ok() && kind == StoreKind::kPostgresS3) {
        absl::StatusOr<std::unique_ptr<store::S3BlobStore>> s3 =
            store::S3BlobStore::Open(S3(NewPrefix()));
        status = s3.status();
        if (s3.ok()) blobs = *std::move(s3);
      } else if (status.ok()) {
        absl::StatusOr<std::unique_ptr<store::FileBlobStore>> files =
            store::FileBlobStore::Open((*dir)->path() / "blobs");
        status = files.status();
        if (files.ok()) blobs = *std::move(files);
      }
      opened = status.ok()
                   ? store::OpenPostgresStore({.conninfo = *db, .blobs = blobs})
                   : absl::StatusOr<std::unique_ptr<store::Store>>(status);
    }
    if (!opened.ok()) {
      state.SkipWithError(opened.status().ToString().c_str());
      return;
    }
    store::Store& target = **opened;
    absl::StatusOr<RunCost> run = RunRobots([&](int r) -> absl::Status {
      store::FrameUpload frame;
      frame.sequence_id = absl::StrCat("robot-", r);
      for (int i = 0; i < kRobotFrames; ++i) {
        frame.index = i;
        frame.encoded = RobotFrames()[r][i];
        absl::StatusOr<store::PutOutcome> put = target.PutFrame(frame);
        if (!put.ok()) return put.status();
      }
      return absl::OkStatus();
    });
    if (!run.ok()) {
      state.SkipWithError(run.status().ToString().c_str());
      return;
    }
    state.SetIterationTime(run->wall_s);
    runs.push_back(*run);
  }
  ReportRobotRuns(state, runs);
}

// Uploads blackswan frames 0..kJobFrames-1 as `sequence`, with the
// annotation of frame 0 (the keyframe).
absl::Status UploadBlackswan(client::Client& client,
                             const std::string& sequence) {
  std::unique_ptr<client::Client::UploadStream> upload = client.StartUpload();
  for (int i = 0; i < kJobFrames; ++i) {
    if (!upload->Write(
            MakeFrame(sequence, i, ReadBytesOrExit(BlackswanFramePath(i))))) {
      break;
    }
  }
  TRANSEG_RETURN_IF_ERROR(upload->Finish().status());
  std::unique_ptr<client::Client::MaskStream> masks = client.StartSubmitMasks();
  v1::Mask keyframe;
  keyframe.set_sequence_id(sequence);
  keyframe.set_index(0);
  keyframe.set_ontology("davis");
  keyframe.set_annotator("replicas-bench");
  keyframe.mutable_labels()->set_width(854);
  keyframe.mutable_labels()->set_height(480);
  keyframe.mutable_labels()->set_png(ReadBytesOrExit(BlackswanMaskPath(0)));
  masks->Write(keyframe);
  return masks->Finish().status();
}

// `jobs` Propagate jobs of as many sequences, all submitted through r1, on
// `replicas` replicas running one job each at a time.
void BM_Propagate(benchmark::State& state, int replicas, int jobs) {
  std::vector<RunCost> runs;
  std::vector<double> job_seconds;
  std::set<std::string> owners_seen;
  int64_t replicas_used = 0;
  for (auto _ : state) {
    absl::StatusOr<std::unique_ptr<Cluster>> cluster =
        Cluster::Start(StoreKind::kPostgresS3, replicas, /*job_workers=*/1);
    if (!cluster.ok()) {
      state.SkipWithError(cluster.status().ToString().c_str());
      return;
    }
    std::vector<std::unique_ptr<client::Client>> clients;
    for (int j = 0; j < jobs; ++j) {
      clients.push_back(client::Client::Connect((*cluster)->target(0)));
      if (absl::Status uploaded =
              UploadBlackswan(*clients.back(), absl::StrCat("drive-", j));
          !uploaded.ok()) {
        state.SkipWithError(uploaded.ToString().c_str());
        return;
      }
    }
    std::latch start(jobs + 1);
    std::vector<absl::Status> results(jobs);
    std::vector<std::string> job_ids(jobs);
    std::vector<double> seconds(jobs);
    std::vector<int> frames(jobs);
    std::vector<std::thread> callers;
    for (int j = 0; j < jobs; ++j) {
      callers.emplace_back([&, j] {
        v1::PropagateRequest request;
        request.set_sequence_id(absl::StrCat("drive-", j));
        start.arrive_and_wait();
        const absl::Time begin = absl::Now();
        results[j] =
            clients[j]->Propagate(request, [&](v1::FrameSegmentation& result) {
              job_ids[j] = result.job_id();
              ++frames[j];
              return true;
            });
        seconds[j] = absl::ToDoubleSeconds(absl::Now() - begin);
      });
    }
    const RunMeter meter;
    start.arrive_and_wait();
    for (std::thread& caller : callers) caller.join();
    const RunCost run = meter.Stop();
    state.SetIterationTime(run.wall_s);
    runs.push_back(run);
    for (int j = 0; j < jobs; ++j) {
      if (!results[j].ok() || frames[j] != kJobFrames) {
        state.SkipWithError(absl::StrCat("job ", j, ": ", results[j].ToString(),
                                         ", ", frames[j], " results")
                                .c_str());
        return;
      }
    }
    absl::StatusOr<std::map<std::string, std::pair<std::string, int64_t>>>
        owners = (*cluster)->JobOwners();
    if (!owners.ok()) {
      state.SkipWithError(owners.status().ToString().c_str());
      return;
    }
    std::set<std::string> used;
    for (int j = 0; j < jobs; ++j) {
      const auto& [owner, attempts] = (*owners)[job_ids[j]];
      used.insert(owner);
      owners_seen.insert(owner);
      job_seconds.push_back(seconds[j]);
      std::fprintf(stderr,
                   "BM_Propagate/%d/%d: drive-%d (job %s) submitted via r1, "
                   "ran on %s (attempts %lld), %.2f s\n",
                   replicas, jobs, j, job_ids[j].c_str(), owner.c_str(),
                   static_cast<long long>(attempts), seconds[j]);
    }
    replicas_used += static_cast<int64_t>(used.size());
  }
  double wall = 0;
  for (const RunCost& run : runs) wall += run.wall_s;
  state.counters["frames_per_s"] =
      static_cast<double>(runs.size()) * jobs * kJobFrames / wall;
  double sum = 0;
  for (const double s : job_seconds) sum += s;
  state.counters["job_s_mean"] =
      job_seconds.empty() ? 0 : sum / static_cast<double>(job_seconds.size());
  state.counters["job_s_max"] =
      job_seconds.empty()
          ? 0
          : *std::max_element(job_seconds.begin(), job_seconds.end());
  state.counters["replicas_used"] = runs.empty()
                                        ? 0
                                        : static_cast<double>(replicas_used) /
                                              static_cast<double>(runs.size());
  ReportCpu(state, runs);
}

void Register() {
  auto upload = [](StoreKind kind, int replicas) {
    benchmark::RegisterBenchmark(
        absl::StrCat("BM_Upload16/", StoreName(kind), "/", replicas).c_str(),
        [kind, replicas](benchmark::State& state) {
          BM_Upload16(state, kind, replicas);
        })
        ->Unit(benchmark::kSecond)
        ->UseManualTime()
        ->Iterations(1);
  };
  upload(StoreKind::kPostgresS3, 1);
  upload(StoreKind::kPostgresS3, 3);
  upload(StoreKind::kPostgresFiles, 1);
  upload(StoreKind::kPostgresFiles, 3);
  upload(StoreKind::kSqlite, 1);
  for (const StoreKind kind : {StoreKind::kPostgresS3, StoreKind::kSqlite}) {
    benchmark::RegisterBenchmark(
        absl::StrCat("BM_StoreUpload16/", StoreName(kind)).c_str(),
        [kind](benchmark::State& state) { BM_StoreUpload16(state, kind); })
        ->Unit(benchmark::kSecond)
        ->UseManualTime()
        ->Iterations(1);
  }
  for (const auto& [replicas, jobs] :
       {std::pair{1, 1}, std::pair{3, 1}, std::pair{1, 3}, std::pair{3, 3}}) {
    benchmark::RegisterBenchmark(
        absl::StrCat("BM_Propagate/", replicas, "/", jobs).c_str(),
        [r = replicas, j = jobs](benchmark::State& state) {
          BM_Propagate(state, r, j);
        })
        ->Unit(benchmark::kSecond)
        ->UseManualTime()
        ->Iterations(1);
  }
}

}  // namespace
}  // namespace transeg::bench

int main(int argc, char** argv) {
  using transeg::bench::servers;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  absl::StatusOr<transeg::testing::PostgresServer*> postgres =
      transeg::testing::SharedPostgresServer();
  if (absl::IsNotFound(postgres.status())) {
    std::fprintf(stderr, "skipped: %s\n",
                 std::string(postgres.status().message()).c_str());
    return 77;
  }
  if (const std::string missing =
          transeg::testing::SwiftServer::MissingPrerequisite();
      !missing.empty()) {
    std::fprintf(stderr, "skipped: %s\n", missing.c_str());
    return 77;
  }
  if (!postgres.ok()) {
    std::fprintf(stderr, "postgres: %s\n",
                 postgres.status().ToString().c_str());
    return 1;
  }
  transeg::bench::SharedServers shared;
  shared.postgres = *postgres;
  absl::StatusOr<std::unique_ptr<transeg::TempDir>> swift_dir =
      transeg::TempDir::Create("transeg_replicas_bench_swift_");
  if (!swift_dir.ok()) return 1;
  shared.swift_dir = *std::move(swift_dir);
  absl::StatusOr<std::unique_ptr<transeg::testing::SwiftServer>> swift =
      transeg::testing::SwiftServer::Start(shared.swift_dir->path());
  if (!swift.ok()) {
    std::fprintf(stderr, "swift: %s\n", swift.status().ToString().c_str());
    return 1;
  }
  shared.swift = *std::move(swift);
  servers = &shared;
  if (absl::Status created =
          transeg::store::S3BlobStore::CreateBucket(transeg::bench::S3(""));
      !created.ok()) {
    std::fprintf(stderr, "bucket: %s\n", created.ToString().c_str());
    return 1;
  }
  transeg::bench::Register();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  servers = nullptr;
  return 0;
}

// File: server/rpc/job_stream_reactor.h
//
// The reactor of one Propagate or SelectFrames call (docs/jobs.md). The
// work is a job on the JobBoard, run by whichever replica's JobRunner
// claims it; this call only submits it and streams its results:
//   - a request without follow_job is submitted as a new job (a random id,
//     the serialized request) and this replica's runner is woken; the
//     call then follows the job from its first result;
//   - a request with follow_job follows that job from result follow_from
//     (a client whose replica went away resumes on another one); its other
//     fields must be unset.
// Each event is parsed back into a Response, completed by `complete` (the
// frame bytes of a Pick with include_images), and sent through the call's
// bounded queue (server/rpc/worker_stream.h); the call ends with the job's
// status. A client that cancels the call that submitted the job cancels
// the job; one that only followed it stops following.
#ifndef TRANSEG_SERVER_RPC_JOB_STREAM_REACTOR_H_
#define TRANSEG_SERVER_RPC_JOB_STREAM_REACTOR_H_

#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/store/job_board.h"
#include "core/util/status_macros.h"
#include "server/jobs/job_runner.h"
#include "server/ops/call_limit.h"
#include "server/rpc/worker_stream.h"

namespace transeg::server {

// Where a call's job lives: the board every replica shares and this
// replica's runner (woken when a job is submitted here). Not owned.
struct JobService {
  store::JobBoard* board = nullptr;
  JobRunner* runner = nullptr;
};

// A new job id: 128 random bits in hex.
std::string NewJobId();

template <typename Request, typename Response>
class JobStreamReactor final
    : public WorkerStreamReactor<grpc::ServerWriteReactor<Response>> {
 public:
  // Completes a result before it is sent; errors end the call.
  using Completion = std::function<absl::Status(Response&)>;

  // Starts the worker. `jobs` outlives the call; `kind` is the job kind
  // the runners dispatch on; `complete` may be empty. Deletes itself when
  // done, giving `slot` back when the stream is over.
  JobStreamReactor(
      CallLimit::Slot slot, JobService jobs, const char* kind,
      const Request& request, Completion complete,
      typename WorkerStreamReactor<grpc::ServerWriteReactor<Response>>::Options
          options)
      : WorkerStreamReactor<grpc::ServerWriteReactor<Response>>(
            std::move(slot), std::move(options)),
        jobs_(jobs),
        kind_(kind),
        request_(request),
        complete_(std::move(complete)) {
    this->StartWorker();  // Last: the worker reads every member above.
  }

 private:
  absl::Status Produce() override {
    std::string id;
    int64_t from = 0;
    const bool submit = request_.follow_job().empty();
    if (submit) {
      id = NewJobId();
      TRANSEG_RETURN_IF_ERROR(
          jobs_.board->Submit(id, kind_, request_.SerializeAsString()));
      jobs_.runner->Wake();
    } else {
      TRANSEG_RETURN_IF_ERROR(CheckFollowOnly());
      id = request_.follow_job();
      from = request_.follow_from();
    }
    const absl::Status status = FollowJob(
        *jobs_.board, id, from,
        [this, &id](const store::JobEvent& event) -> absl::Status {
          Response response;
          if (!response.ParseFromString(event.payload)) {
            return absl::DataLossError(absl::StrCat(
                "job ", id, ": result ", event.seq, " does not parse"));
          }
          if (complete_) TRANSEG_RETURN_IF_ERROR(complete_(response));
          return this->Send(std::move(response));
        },
        [this] { return this->cancelled(); });
    if (submit && this->cancelled()) {
      // The submitting client gave up: so does the job (best effort; a
      // board that cannot be reached lets it finish).
      jobs_.board->Cancel(id).IgnoreError();
    }
    return status;
  }

  // A follow request carries follow_job, follow_from and at most the
  // fields that shape its stream (include_images), nothing of a new job.
  absl::Status CheckFollowOnly() const {
    if (request_.follow_from() < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("follow_from ", request_.follow_from(), " is negative"));
    }
    Request rest = request_;
    rest.clear_follow_job();
    rest.clear_follow_from();
    if constexpr (requires { rest.clear_include_images(); }) {
      rest.clear_include_images();
    }
    if (rest.ByteSizeLong() != 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "follow_job ", request_.follow_job(),
          ": a request that follows a job sets no other field (it has ",
          rest.ShortDebugString(), ")"));
    }
    return absl::OkStatus();
  }

  const JobService jobs_;
  const char* const kind_;
  const Request request_;
  const Completion complete_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_JOB_STREAM_REACTOR_H_

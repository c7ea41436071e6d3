#include "core/store/sqlite_store.h"

#include <sqlite3.h>

#include <chrono>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/store/file_blob_store.h"
#include "core/store/sqlite_schema.h"
#include "core/store/sqlite_statement.h"
#include "core/store/store.h"
#include "core/store/upload_checks.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The columns ListFrames selects, in the order FrameRecordFromRow reads
// them.
constexpr const char* kFrameColumns =
    "idx, sha256, format, size_bytes, capture_time_ns, camera_id, robot_id, "
    "stored_ns";

// The frame of sequence `id`, whose frames are all `size`.
FrameRecord FrameRecordFromRow(const SqliteStatement& q, const std::string& id,
                               cv::Size size) {
  FrameRecord r;
  r.sequence_id = id;
  r.index = q.Int(0);
  r.sha256 = q.Text(1);
  r.format = q.Text(2);
  r.size_bytes = q.Int(3);
  r.capture_time_ns = q.Int(4);
  r.camera_id = q.Text(5);
  r.robot_id = q.Text(6);
  r.stored_time_ns = q.Int(7);
  r.width = size.width;
  r.height = size.height;
  return r;
}

// The columns every mask query selects, in the order MaskRecordFromRow
// reads them.
constexpr const char* kMaskColumns =
    "idx, sha256, ontology, author, confidence, size_bytes, stored_ns";

MaskRecord MaskRecordFromRow(const SqliteStatement& q, const std::string& id,
                             MaskKind kind) {
  MaskRecord r;
  r.sequence_id = id;
  r.index = q.Int(0);
  r.kind = kind;
  r.sha256 = q.Text(1);
  r.ontology = q.Text(2);
  r.author = q.Text(3);
  r.confidence = q.Real(4);
  r.size_bytes = q.Int(5);
  r.stored_time_ns = q.Int(6);
  return r;
}

// The columns every pick query selects, in the order PickRecordFromRow
// reads them.
constexpr const char* kPickColumns =
    "idx, round, rank, diversity, uncertainty, score, strategy, batch_begin, "
    "batch_end, stored_ns";

PickRecord PickRecordFromRow(const SqliteStatement& q, const std::string& id) {
  PickRecord r;
  r.sequence_id = id;
  r.index = q.Int(0);
  r.round = static_cast<int>(q.Int(1));
  r.rank = static_cast<int>(q.Int(2));
  r.diversity = q.Real(3);
  r.uncertainty = q.Real(4);
  r.score = q.Real(5);
  r.strategy = q.Text(6);
  r.batch = {q.Int(7), q.Int(8)};
  r.stored_time_ns = q.Int(9);
  return r;
}

// The intrinsics in columns first..first+3 (fx, fy, cx, cy), or
// std::nullopt when they are NULL (PutFrame sets all four or none).
std::optional<CameraIntrinsics> IntrinsicsFromRow(const SqliteStatement& q,
                                                  int first) {
  if (q.IsNull(first)) return std::nullopt;
  return CameraIntrinsics{q.Real(first), q.Real(first + 1), q.Real(first + 2),
                          q.Real(first + 3)};
}

// The sequences columns every sequence query selects after its id, in the
// order SequenceHeaderFromRow reads them.
constexpr const char* kSequenceColumns =
    "width, height, created_ns, updated_ns, fx, fy, cx, cy";

// The sequences row of `id` read from columns first.. (kSequenceColumns);
// the frame statistics are left for LoadSequence.
SequenceInfo SequenceHeaderFromRow(const SqliteStatement& q,
                                   const std::string& id, int first) {
  SequenceInfo info;
  info.id = id;
  info.width = static_cast<int>(q.Int(first));
  info.height = static_cast<int>(q.Int(first + 1));
  info.created_time_ns = q.Int(first + 2);
  info.updated_time_ns = q.Int(first + 3);
  info.intrinsics = IntrinsicsFromRow(q, first + 4);
  return info;
}

class SqliteStore final : public Store {
 public:
  SqliteStore(sqlite3* db, std::unique_ptr<FileBlobStore> blobs,
              int64_t max_frame_bytes, int64_t max_frame_pixels)
      : db_(db),
        blobs_(std::move(blobs)),
        max_frame_bytes_(max_frame_bytes),
        max_frame_pixels_(max_frame_pixels) {}
  ~SqliteStore() override { sqlite3_close(db_); }

  absl::StatusOr<PutOutcome> PutFrame(const FrameUpload& frame) override;
  absl::StatusOr<SequenceInfo> GetSequence(
      const std::string& id) const override;
  absl::StatusOr<std::vector<SequenceInfo>> ListSequences() const override;
  absl::StatusOr<std::vector<FrameRecord>> ListFrames(
      const std::string& id, int64_t begin, int64_t end) const override;
  absl::StatusOr<std::string> ReadFrame(const std::string& id,
                                        int64_t index) const override;
  absl::StatusOr<MaskOutcome> PutMask(const MaskUpload& mask) override;
  absl::StatusOr<std::vector<MaskRecord>> ListMasks(
      const std::string& id, MaskKind kind) const override;
  absl::StatusOr<std::string> ReadMask(const std::string& id, int64_t index,
                                       MaskKind kind) const override;
  absl::Status PutPicks(int round, const std::vector<std::string>& sequences,
                        const std::vector<PickRecord>& picks) override;
  absl::StatusOr<std::vector<PickRecord>> ListPicks(
      const std::string& id) const override;

 private:
  // The sequence's frame size. Errors: NOT_FOUND for an unknown sequence.
  absl::StatusOr<cv::Size> SequenceSize(const std::string& id) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The mask row at (id, index, kind), or std::nullopt.
  absl::StatusOr<std::optional<MaskRecord>> StoredMask(const std::string& id,
                                                       int64_t index,
                                                       MaskKind kind) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // In one transaction: stores or replaces the row of `mask`, whose blob
  // `digest` is durable already.
  absl::StatusOr<MaskOutcome> UpsertMaskRow(const MaskUpload& mask,
                                            const std::string& digest)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Digest stored at (id, index), or "" when the index is free.
  absl::StatusOr<std::string> StoredDigest(const std::string& id,
                                           int64_t index) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // `header` completed with its frame count, ranges and bytes.
  absl::StatusOr<SequenceInfo> LoadSequence(SequenceInfo header) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // In one transaction: re-checks (id, index) and the sequence's size and
  // intrinsics, then inserts the row of `frame`, whose blob is durable
  // already, or only sets the sequence's intrinsics when the frame is
  // stored. `record` carries the digest, format and size.
  absl::StatusOr<PutOutcome> InsertRow(const FrameUpload& frame,
                                       const FrameRecord& record)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  mutable absl::Mutex mu_;
  sqlite3* const db_ ABSL_GUARDED_BY(mu_);
  const std::unique_ptr<BlobStore> blobs_;
  const int64_t max_frame_bytes_;
  const int64_t max_frame_pixels_;
};

absl::StatusOr<std::string> SqliteStore::StoredDigest(const std::string& id,
                                                      int64_t index) const {
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(
          db_,
          "SELECT sha256 FROM frames WHERE sequence_id = ?1 AND idx = ?2"));
  q.Bind(1, id);
  q.Bind(2, index);
  TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
  return row ? q.Text(0) : std::string();
}

absl::StatusOr<PutOutcome> SqliteStore::PutFrame(const FrameUpload& frame) {
  TRANSEG_RETURN_IF_ERROR(CheckFrameUpload(frame, max_frame_bytes_));
  const std::string digest = Sha256Hex(frame.encoded);
  {
    // Cheap early answer for re-sent frames: no decode, no blob write.
    absl::MutexLock lock(&mu_);
    TRANSEG_ASSIGN_OR_RETURN(std::string stored,
                             StoredDigest(frame.sequence_id, frame.index));
    TRANSEG_RETURN_IF_ERROR(CheckStoredDigest(frame, digest, stored));
    if (stored == digest) {
      if (!frame.intrinsics) return PutOutcome::kAlreadyPresent;
      // Stored already, so no decode: only the intrinsics rule is left, and
      // InsertRow applies it in a transaction.
      FrameRecord known;
      known.sha256 = digest;
      return InsertRow(frame, known);
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(const FrameRecord record,
                           DescribeFrame(frame, digest, max_frame_pixels_));

  // The blob is durable before any row names it (see file_blob_store.h).
  TRANSEG_RETURN_IF_ERROR(blobs_->Put(frame.encoded).status());
  absl::MutexLock lock(&mu_);
  return InsertRow(frame, record);
}

absl::StatusOr<PutOutcome> SqliteStore::InsertRow(const FrameUpload& frame,
                                                  const FrameRecord& record) {
  // Everything below runs in the transaction; any early return rolls back.
  TRANSEG_ASSIGN_OR_RETURN(SqliteTransaction transaction,
                           SqliteTransaction::Begin(db_));
  // Re-check under the transaction: another upload may have won the race.
  TRANSEG_ASSIGN_OR_RETURN(const std::string stored,
                           StoredDigest(frame.sequence_id, frame.index));
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(db_,
                               "SELECT width, height, fx, fy, cx, cy FROM "
                               "sequences WHERE id = ?1"));
  q.Bind(1, frame.sequence_id);
  TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
  std::optional<StoredSequence> sequence;
  if (row) {
    sequence =
        StoredSequence{static_cast<int>(q.Int(0)), static_cast<int>(q.Int(1)),
                       IntrinsicsFromRow(q, 2)};
  }
  TRANSEG_ASSIGN_OR_RETURN(const FrameWrite write,
                           PlanFrameWrite(frame, record, stored, sequence));
  const bool already_present = !write.insert_frame;
  const bool set_intrinsics = write.set_intrinsics;
  if (already_present && !set_intrinsics) {
    TRANSEG_RETURN_IF_ERROR(transaction.Commit());
    return PutOutcome::kAlreadyPresent;
  }
  const int64_t now = NowNs();
  const char* sequence_sql =
      !row ? "INSERT INTO sequences (id, updated_ns, created_ns, width, "
             "height, fx, fy, cx, cy) VALUES (?1, ?2, ?2, ?3, ?4, ?5, ?6, "
             "?7, ?8)"
      : already_present
          ? "UPDATE sequences SET fx = ?5, fy = ?6, cx = ?7, cy = ?8 "
            "WHERE id = ?1"
      : set_intrinsics
          ? "UPDATE sequences SET updated_ns = ?2, fx = ?5, fy = ?6, "
            "cx = ?7, cy = ?8 WHERE id = ?1"
          : "UPDATE sequences SET updated_ns = ?2 WHERE id = ?1";
  TRANSEG_ASSIGN_OR_RETURN(SqliteStatement upsert,
                           SqliteStatement::Prepare(db_, sequence_sql));
  upsert.Bind(1, frame.sequence_id);
  if (!already_present) upsert.Bind(2, now);
  if (!row) {
    upsert.Bind(3, int64_t{record.width});
    upsert.Bind(4, int64_t{record.height});
  }
  // Unbound parameters are NULL: a new sequence without intrinsics.
  if (set_intrinsics) {
    upsert.Bind(5, frame.intrinsics->fx);
    upsert.Bind(6, frame.intrinsics->fy);
    upsert.Bind(7, frame.intrinsics->cx);
    upsert.Bind(8, frame.intrinsics->cy);
  }
  TRANSEG_RETURN_IF_ERROR(upsert.Step().status());
  if (already_present) {
    TRANSEG_RETURN_IF_ERROR(transaction.Commit());
    return PutOutcome::kAlreadyPresent;
  }
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement insert,
      SqliteStatement::Prepare(
          db_,
          "INSERT INTO frames (sequence_id, idx, sha256, format, size_bytes, "
          "capture_time_ns, camera_id, robot_id, stored_ns) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)"));
  insert.Bind(1, frame.sequence_id);
  insert.Bind(2, frame.index);
  insert.Bind(3, record.sha256);
  insert.Bind(4, record.format);
  insert.Bind(5, static_cast<int64_t>(frame.encoded.size()));
  insert.Bind(6, frame.capture_time_ns);
  insert.Bind(7, frame.camera_id);
  insert.Bind(8, frame.robot_id);
  insert.Bind(9, now);
  TRANSEG_RETURN_IF_ERROR(insert.Step().status());
  TRANSEG_RETURN_IF_ERROR(transaction.Commit());
  return PutOutcome::kStored;
}

absl::StatusOr<SequenceInfo> SqliteStore::LoadSequence(
    SequenceInfo header) const {
  SequenceInfo info = std::move(header);
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(db_,
                               "SELECT idx, size_bytes FROM frames WHERE "
                               "sequence_id = ?1 ORDER BY idx"));
  q.Bind(1, info.id);
  TRANSEG_ASSIGN_OR_RETURN(
      const std::vector<int64_t> indices,
      CollectRows<int64_t>(q, [&info](const SqliteStatement& row) {
        info.total_bytes += row.Int(1);
        return row.Int(0);
      }));
  info.frame_count = static_cast<int64_t>(indices.size());
  info.stored_ranges = IndicesToRanges(indices);
  return info;
}

absl::StatusOr<SequenceInfo> SqliteStore::GetSequence(
    const std::string& id) const {
  absl::MutexLock lock(&mu_);
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(db_,
                               absl::StrCat("SELECT ", kSequenceColumns,
                                            " FROM sequences WHERE id = ?1")));
  q.Bind(1, id);
  TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
  if (!row) return SequenceNotFoundError(id);
  return LoadSequence(SequenceHeaderFromRow(q, id, 0));
}

absl::StatusOr<std::vector<SequenceInfo>> SqliteStore::ListSequences() const {
  absl::MutexLock lock(&mu_);
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q, SqliteStatement::Prepare(
                             db_, absl::StrCat("SELECT id, ", kSequenceColumns,
                                               " FROM sequences ORDER BY id")));
  return CollectRows<SequenceInfo>(q, [this](const SqliteStatement& row) {
    mu_.AssertHeld();
    return LoadSequence(SequenceHeaderFromRow(row, row.Text(0), 1));
  });
}

absl::StatusOr<std::vector<FrameRecord>> SqliteStore::ListFrames(
    const std::string& id, int64_t begin, int64_t end) const {
  absl::MutexLock lock(&mu_);
  TRANSEG_ASSIGN_OR_RETURN(const cv::Size size, SequenceSize(id));
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(
          db_, absl::StrCat("SELECT ", kFrameColumns,
                            " FROM frames WHERE sequence_id = ?1 AND "
                            "idx >= ?2 AND idx < ?3 ORDER BY idx")));
  q.Bind(1, id);
  q.Bind(2, begin);
  q.Bind(3, end);
  return CollectRows<FrameRecord>(q, [&](const SqliteStatement& row) {
    return FrameRecordFromRow(row, id, size);
  });
}

absl::StatusOr<std::string> SqliteStore::ReadFrame(const std::string& id,
                                                   int64_t index) const {
  std::string digest;
  {
    absl::MutexLock lock(&mu_);
    TRANSEG_ASSIGN_OR_RETURN(digest, StoredDigest(id, index));
  }
  if (digest.empty()) return FrameNotStoredError(id, index);
  return blobs_->Get(digest);
}

absl::StatusOr<cv::Size> SqliteStore::SequenceSize(
    const std::string& id) const {
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(
          db_, "SELECT width, height FROM sequences WHERE id = ?1"));
  q.Bind(1, id);
  TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
  if (!row) return SequenceNotFoundError(id);
  return cv::Size(static_cast<int>(q.Int(0)), static_cast<int>(q.Int(1)));
}

absl::StatusOr<std::optional<MaskRecord>> SqliteStore::StoredMask(
    const std::string& id, int64_t index, MaskKind kind) const {
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(
          db_, absl::StrCat("SELECT ", kMaskColumns,
                            " FROM label_maps WHERE sequence_id = ?1 AND "
                            "kind = ?2 AND idx = ?3")));
  q.Bind(1, id);
  q.Bind(2, MaskKindName(kind));
  q.Bind(3, index);
  TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
  if (!row) return std::optional<MaskRecord>();
  return std::optional<MaskRecord>(MaskRecordFromRow(q, id, kind));
}

absl::StatusOr<MaskOutcome> SqliteStore::PutMask(const MaskUpload& mask) {
  TRANSEG_RETURN_IF_ERROR(CheckMaskUpload(mask, max_frame_bytes_));
  const std::string digest = Sha256Hex(mask.png);
  cv::Size frame_size;
  {
    absl::MutexLock lock(&mu_);
    absl::StatusOr<cv::Size> size = SequenceSize(mask.sequence_id);
    if (!size.ok()) {
      return MaskError(size.status().code(), mask, size.status().message());
    }
    frame_size = *size;
    TRANSEG_ASSIGN_OR_RETURN(std::string frame_digest,
                             StoredDigest(mask.sequence_id, mask.index));
    if (frame_digest.empty()) {
      return MaskError(absl::StatusCode::kOutOfRange, mask,
                       "the frame is not stored");
    }
    TRANSEG_ASSIGN_OR_RETURN(
        std::optional<MaskRecord> stored,
        StoredMask(mask.sequence_id, mask.index, mask.kind));
    if (stored && SameMask(*stored, mask, digest)) {
      return MaskOutcome::kUnchanged;
    }
  }
  TRANSEG_RETURN_IF_ERROR(
      CheckMaskImage(mask, frame_size.width, frame_size.height));
  // The blob is durable before the row names it (see file_blob_store.h).
  TRANSEG_RETURN_IF_ERROR(blobs_->Put(mask.png).status());
  absl::MutexLock lock(&mu_);
  return UpsertMaskRow(mask, digest);
}

absl::StatusOr<MaskOutcome> SqliteStore::UpsertMaskRow(
    const MaskUpload& mask, const std::string& digest) {
  TRANSEG_ASSIGN_OR_RETURN(SqliteTransaction transaction,
                           SqliteTransaction::Begin(db_));
  TRANSEG_ASSIGN_OR_RETURN(const std::optional<MaskRecord> stored,
                           StoredMask(mask.sequence_id, mask.index, mask.kind));
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement upsert,
      SqliteStatement::Prepare(
          db_,
          "INSERT INTO label_maps (sequence_id, idx, kind, sha256, ontology, "
          "author, confidence, size_bytes, stored_ns) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) "
          "ON CONFLICT (sequence_id, kind, idx) DO UPDATE SET "
          "sha256 = excluded.sha256, ontology = excluded.ontology, "
          "author = excluded.author, confidence = excluded.confidence, "
          "size_bytes = excluded.size_bytes, stored_ns = excluded.stored_ns"));
  upsert.Bind(1, mask.sequence_id);
  upsert.Bind(2, mask.index);
  upsert.Bind(3, MaskKindName(mask.kind));
  upsert.Bind(4, digest);
  upsert.Bind(5, mask.ontology);
  upsert.Bind(6, mask.author);
  upsert.Bind(7, mask.confidence);
  upsert.Bind(8, static_cast<int64_t>(mask.png.size()));
  upsert.Bind(9, NowNs());
  TRANSEG_RETURN_IF_ERROR(upsert.Step().status());
  TRANSEG_RETURN_IF_ERROR(transaction.Commit());
  return stored.has_value() ? MaskOutcome::kReplaced : MaskOutcome::kStored;
}

absl::StatusOr<std::vector<MaskRecord>> SqliteStore::ListMasks(
    const std::string& id, MaskKind kind) const {
  absl::MutexLock lock(&mu_);
  TRANSEG_RETURN_IF_ERROR(SequenceSize(id).status());
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(
          db_, absl::StrCat("SELECT ", kMaskColumns,
                            " FROM label_maps WHERE sequence_id = ?1 AND "
                            "kind = ?2 ORDER BY idx")));
  q.Bind(1, id);
  q.Bind(2, MaskKindName(kind));
  return CollectRows<MaskRecord>(q, [&](const SqliteStatement& row) {
    return MaskRecordFromRow(row, id, kind);
  });
}

absl::StatusOr<std::string> SqliteStore::ReadMask(const std::string& id,
                                                  int64_t index,
                                                  MaskKind kind) const {
  std::optional<MaskRecord> stored;
  {
    absl::MutexLock lock(&mu_);
    TRANSEG_ASSIGN_OR_RETURN(stored, StoredMask(id, index, kind));
  }
  if (!stored) return MaskNotStoredError(id, index, kind);
  return blobs_->Get(stored->sha256);
}

absl::Status SqliteStore::PutPicks(int round,
                                   const std::vector<std::string>& sequences,
                                   const std::vector<PickRecord>& picks) {
  TRANSEG_RETURN_IF_ERROR(CheckPicksRound(round));
  absl::MutexLock lock(&mu_);
  TRANSEG_ASSIGN_OR_RETURN(SqliteTransaction transaction,
                           SqliteTransaction::Begin(db_));
  for (const std::string& id : sequences) {
    TRANSEG_RETURN_IF_ERROR(SequenceSize(id).status());
    TRANSEG_ASSIGN_OR_RETURN(
        SqliteStatement erase,
        SqliteStatement::Prepare(
            db_, "DELETE FROM picks WHERE sequence_id = ?1 AND round = ?2"));
    erase.Bind(1, id);
    erase.Bind(2, static_cast<int64_t>(round));
    TRANSEG_RETURN_IF_ERROR(erase.Step().status());
  }
  const int64_t now = NowNs();
  for (const PickRecord& pick : picks) {
    TRANSEG_RETURN_IF_ERROR(CheckPickInRound(pick, round, sequences));
    TRANSEG_ASSIGN_OR_RETURN(std::string digest,
                             StoredDigest(pick.sequence_id, pick.index));
    if (digest.empty()) return PickFrameNotStoredError(pick);
    TRANSEG_ASSIGN_OR_RETURN(
        SqliteStatement insert,
        SqliteStatement::Prepare(
            db_, absl::StrCat("INSERT INTO picks (sequence_id, ", kPickColumns,
                              ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, "
                              "?10, ?11)")));
    insert.Bind(1, pick.sequence_id);
    insert.Bind(2, pick.index);
    insert.Bind(3, static_cast<int64_t>(pick.round));
    insert.Bind(4, static_cast<int64_t>(pick.rank));
    insert.Bind(5, pick.diversity);
    insert.Bind(6, pick.uncertainty);
    insert.Bind(7, pick.score);
    insert.Bind(8, pick.strategy);
    insert.Bind(9, pick.batch.begin);
    insert.Bind(10, pick.batch.end);
    insert.Bind(11, now);
    TRANSEG_RETURN_IF_ERROR(insert.Step().status());
  }
  return transaction.Commit();
}

absl::StatusOr<std::vector<PickRecord>> SqliteStore::ListPicks(
    const std::string& id) const {
  absl::MutexLock lock(&mu_);
  TRANSEG_RETURN_IF_ERROR(SequenceSize(id).status());
  TRANSEG_ASSIGN_OR_RETURN(
      SqliteStatement q,
      SqliteStatement::Prepare(
          db_, absl::StrCat("SELECT ", kPickColumns,
                            " FROM picks WHERE sequence_id = ?1 ORDER BY "
                            "round, rank")));
  q.Bind(1, id);
  return CollectRows<PickRecord>(q, [&id](const SqliteStatement& row) {
    return PickRecordFromRow(row, id);
  });
}

}  // namespace

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(
    const SqliteStoreOptions& options) {
  if (options.data_dir.empty())
    return absl::InvalidArgumentError("data_dir is empty");
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(options.data_dir));
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<FileBlobStore> blobs,
                           FileBlobStore::Open(options.data_dir / "blobs"));
  const std::filesystem::path db_path = options.data_dir / "transeg.db";
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(
          db_path.c_str(), &db,
          SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
          nullptr) != SQLITE_OK) {
    absl::Status status = absl::InternalError(
        absl::StrCat("cannot open ", db_path.string(), ": ",
                     db ? sqlite3_errmsg(db) : "out of memory"));
    sqlite3_close(db);
    return status;
  }
  sqlite3_busy_timeout(db, 10000);
  auto store = std::make_unique<SqliteStore>(
      db, std::move(blobs), options.max_frame_bytes, options.max_frame_pixels);
  TRANSEG_RETURN_IF_ERROR(InitSqliteSchema(db, db_path));
  return store;
}

}  // namespace transeg::store

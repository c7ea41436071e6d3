#include "core/store/postgres_store.h"

#include <algorithm>
#include <chrono>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/store/postgres_connection.h"
#include "core/store/postgres_schema.h"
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

// The intrinsics in columns first..first+3 (fx, fy, cx, cy) of `row`, or
// std::nullopt when they are NULL (PutFrame sets all four or none).
std::optional<CameraIntrinsics> IntrinsicsFromRow(const PgResult& r, int row,
                                                  int first) {
  if (r.IsNull(row, first)) return std::nullopt;
  return CameraIntrinsics{r.Real(row, first), r.Real(row, first + 1),
                          r.Real(row, first + 2), r.Real(row, first + 3)};
}

// Every sequence query selects these, then the index and size of one of its
// frames (NULL for a sequence without frames), ordered by id and index:
// one statement, so one snapshot, however many writers there are.
constexpr const char* kSequenceColumns =
    "s.id, s.width, s.height, s.created_ns, s.updated_ns, s.fx, s.fy, s.cx, "
    "s.cy, f.idx, f.size_bytes";

// The sequences of rows selected as kSequenceColumns, with their frame
// statistics.
std::vector<SequenceInfo> SequencesFromRows(const PgResult& r) {
  std::vector<SequenceInfo> sequences;
  std::vector<int64_t> indices;
  auto finish = [&] {
    if (sequences.empty()) return;
    sequences.back().frame_count = static_cast<int64_t>(indices.size());
    sequences.back().stored_ranges = IndicesToRanges(indices);
    indices.clear();
  };
  for (int row = 0; row < r.rows(); ++row) {
    std::string id = r.Text(row, 0);
    if (sequences.empty() || sequences.back().id != id) {
      finish();
      SequenceInfo info;
      info.id = std::move(id);
      info.width = static_cast<int>(r.Int(row, 1));
      info.height = static_cast<int>(r.Int(row, 2));
      info.created_time_ns = r.Int(row, 3);
      info.updated_time_ns = r.Int(row, 4);
      info.intrinsics = IntrinsicsFromRow(r, row, 5);
      sequences.push_back(std::move(info));
    }
    if (r.IsNull(row, 9)) continue;
    indices.push_back(r.Int(row, 9));
    sequences.back().total_bytes += r.Int(row, 10);
  }
  finish();
  return sequences;
}

// The frame of rows selected as in ListFrames, in sequence `id` of `width`
// x `height` frames.
FrameRecord FrameRecordFromRow(const PgResult& r, int row,
                               const std::string& id, int width, int height) {
  FrameRecord f;
  f.sequence_id = id;
  f.index = r.Int(row, 2);
  f.sha256 = r.Text(row, 3);
  f.format = r.Text(row, 4);
  f.size_bytes = r.Int(row, 5);
  f.capture_time_ns = r.Int(row, 6);
  f.camera_id = r.Text(row, 7);
  f.robot_id = r.Text(row, 8);
  f.stored_time_ns = r.Int(row, 9);
  f.width = width;
  f.height = height;
  return f;
}

class PostgresStore final : public Store {
 public:
  PostgresStore(const PostgresStoreOptions& options, PgConninfo info)
      : pool_(std::move(info), options.pool_size, options.connect_timeout_s),
        blobs_(options.blobs),
        max_frame_bytes_(options.max_frame_bytes),
        max_frame_pixels_(options.max_frame_pixels) {}

  PgConnectionPool& pool() { return pool_; }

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
  // Digest stored at (id, index), or "" when the index is free.
  absl::StatusOr<std::string> StoredDigest(const std::string& id,
                                           int64_t index) const;
  // PutFrame's transaction on `conn`: locks the sequence's row (creating it
  // for a new sequence), re-reads the index, applies PlanFrameWrite and
  // writes. `record` carries the digest, format and size (only the digest
  // when the frame is known to be stored).
  absl::StatusOr<PutOutcome> CommitFrame(PgConnection& conn,
                                         const FrameUpload& frame,
                                         const FrameRecord& record) const;

  PgConnectionPool pool_;
  const std::shared_ptr<BlobStore> blobs_;
  const int64_t max_frame_bytes_;
  const int64_t max_frame_pixels_;
};

absl::StatusOr<std::string> PostgresStore::StoredDigest(const std::string& id,
                                                        int64_t index) const {
  std::string digest;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(PgResult r,
                             conn.Exec("SELECT sha256 FROM frames "
                                       "WHERE sequence_id = $1 AND idx = $2",
                                       {id, index}));
    digest = r.rows() == 0 ? "" : r.Text(0, 0);
    return absl::OkStatus();
  }));
  return digest;
}

absl::StatusOr<PutOutcome> PostgresStore::PutFrame(const FrameUpload& frame) {
  TRANSEG_RETURN_IF_ERROR(CheckFrameUpload(frame, max_frame_bytes_));
  const std::string digest = Sha256Hex(frame.encoded);
  // Cheap early answer for re-sent frames: no decode, no blob write.
  TRANSEG_ASSIGN_OR_RETURN(const std::string stored,
                           StoredDigest(frame.sequence_id, frame.index));
  TRANSEG_RETURN_IF_ERROR(CheckStoredDigest(frame, digest, stored));
  FrameRecord record;
  if (stored == digest) {
    if (!frame.intrinsics) return PutOutcome::kAlreadyPresent;
    // Stored already, so no decode: only the intrinsics rule is left, and
    // CommitFrame applies it in a transaction.
    record.sha256 = digest;
  } else {
    TRANSEG_ASSIGN_OR_RETURN(record,
                             DescribeFrame(frame, digest, max_frame_pixels_));
    // The blob is durable before any row names it (blob_store.h).
    TRANSEG_RETURN_IF_ERROR(blobs_->Put(frame.encoded).status());
  }
  PutOutcome outcome = PutOutcome::kAlreadyPresent;
  TRANSEG_RETURN_IF_ERROR(
      pool_.Transact([&](PgConnection& conn) -> absl::Status {
        TRANSEG_ASSIGN_OR_RETURN(outcome, CommitFrame(conn, frame, record));
        return absl::OkStatus();
      }));
  return outcome;
}

absl::StatusOr<PutOutcome> PostgresStore::CommitFrame(
    PgConnection& conn, const FrameUpload& frame,
    const FrameRecord& record) const {
  const std::string& id = frame.sequence_id;
  const bool known_stored = record.width == 0;
  // Every writer of a frame of this sequence, in any replica, takes this
  // row lock first and holds it to COMMIT. So between the re-read of the
  // index below and the COMMIT no other writer can store the index or
  // create the sequence with another size: the checks of PlanFrameWrite
  // stay true until the row is durable. (FOR NO KEY UPDATE: readers and the
  // foreign-key checks of new frames are not blocked.)
  constexpr const char* kLockSequence =
      "SELECT width, height, fx, fy, cx, cy FROM sequences WHERE id = $1 "
      "FOR NO KEY UPDATE";
  TRANSEG_ASSIGN_OR_RETURN(PgResult s, conn.Exec(kLockSequence, {id}));
  std::optional<StoredSequence> sequence;
  if (s.rows() == 0 && !known_stored) {
    // A new sequence, made with this frame's size. A concurrent creator
    // makes this INSERT wait for its COMMIT and then do nothing; the lock
    // is then taken on its row.
    const int64_t now = NowNs();
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult inserted,
        conn.Exec("INSERT INTO sequences (id, width, height, created_ns, "
                  "updated_ns) VALUES ($1, $2, $3, $4, $4) "
                  "ON CONFLICT (id) DO NOTHING",
                  {id, record.width, record.height, now}));
    if (inserted.affected_rows() == 0) {
      TRANSEG_ASSIGN_OR_RETURN(s, conn.Exec(kLockSequence, {id}));
    } else {
      sequence = StoredSequence{record.width, record.height, std::nullopt};
    }
  }
  if (s.rows() > 0) {
    sequence = StoredSequence{static_cast<int>(s.Int(0, 0)),
                              static_cast<int>(s.Int(0, 1)),
                              IntrinsicsFromRow(s, 0, 2)};
  }
  // Re-check under the lock: another upload may have won the race.
  TRANSEG_ASSIGN_OR_RETURN(PgResult f,
                           conn.Exec("SELECT sha256 FROM frames "
                                     "WHERE sequence_id = $1 AND idx = $2",
                                     {id, frame.index}));
  const std::string stored = f.rows() == 0 ? "" : f.Text(0, 0);
  if (known_stored && stored != record.sha256) {
    // Frames are never deleted, so the frame seen before is still there.
    return absl::InternalError(
        absl::StrCat("frame ", FrameName(id, frame.index),
                     " was stored and is gone from ", pool_.info().where()));
  }
  TRANSEG_ASSIGN_OR_RETURN(const FrameWrite write,
                           PlanFrameWrite(frame, record, stored, sequence));
  if (write.set_intrinsics) {
    const CameraIntrinsics& k = *frame.intrinsics;
    TRANSEG_RETURN_IF_ERROR(
        conn.Exec("UPDATE sequences SET fx = $2, fy = $3, cx = $4, cy = $5 "
                  "WHERE id = $1",
                  {id, k.fx, k.fy, k.cx, k.cy})
            .status());
  }
  if (!write.insert_frame) return PutOutcome::kAlreadyPresent;
  const int64_t now = NowNs();
  // The primary key is the last guard of write-once. With the lock above it
  // cannot conflict; if it ever does, the transaction is retried (ABORTED)
  // and its re-read gives the right answer.
  TRANSEG_ASSIGN_OR_RETURN(
      PgResult inserted,
      conn.Exec(
          "INSERT INTO frames (sequence_id, idx, sha256, format, "
          "size_bytes, capture_time_ns, camera_id, robot_id, stored_ns) "
          "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) "
          "ON CONFLICT (sequence_id, idx) DO NOTHING",
          {id, frame.index, record.sha256, record.format, record.size_bytes,
           frame.capture_time_ns, frame.camera_id, frame.robot_id, now}));
  if (inserted.affected_rows() == 0) {
    return absl::AbortedError(
        absl::StrCat("frame ", FrameName(id, frame.index),
                     " was stored by a writer that did not lock its sequence"));
  }
  // Replicas' clocks differ a little: the update time never goes back.
  TRANSEG_RETURN_IF_ERROR(
      conn.Exec("UPDATE sequences SET updated_ns = GREATEST(updated_ns, $2) "
                "WHERE id = $1",
                {id, now})
          .status());
  return PutOutcome::kStored;
}

absl::StatusOr<SequenceInfo> PostgresStore::GetSequence(
    const std::string& id) const {
  std::vector<SequenceInfo> found;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec(absl::StrCat("SELECT ", kSequenceColumns,
                               " FROM sequences s LEFT JOIN frames f ON "
                               "f.sequence_id = s.id WHERE s.id = $1 "
                               "ORDER BY f.idx"),
                  {id}));
    found = SequencesFromRows(r);
    return absl::OkStatus();
  }));
  if (found.empty()) return SequenceNotFoundError(id);
  return std::move(found.front());
}

absl::StatusOr<std::vector<SequenceInfo>> PostgresStore::ListSequences() const {
  std::vector<SequenceInfo> sequences;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec(absl::StrCat("SELECT ", kSequenceColumns,
                               " FROM sequences s LEFT JOIN frames f ON "
                               "f.sequence_id = s.id ORDER BY s.id, f.idx")));
    sequences = SequencesFromRows(r);
    return absl::OkStatus();
  }));
  return sequences;
}

absl::StatusOr<std::vector<FrameRecord>> PostgresStore::ListFrames(
    const std::string& id, int64_t begin, int64_t end) const {
  std::vector<FrameRecord> frames;
  bool sequence_found = false;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec("SELECT s.width, s.height, f.idx, f.sha256, f.format, "
                  "f.size_bytes, f.capture_time_ns, f.camera_id, f.robot_id, "
                  "f.stored_ns FROM sequences s LEFT JOIN frames f ON "
                  "f.sequence_id = s.id AND f.idx >= $2 AND f.idx < $3 "
                  "WHERE s.id = $1 ORDER BY f.idx",
                  {id, begin, end}));
    frames.clear();
    sequence_found = r.rows() > 0;
    for (int row = 0; row < r.rows(); ++row) {
      if (r.IsNull(row, 2)) continue;
      frames.push_back(FrameRecordFromRow(r, row, id,
                                          static_cast<int>(r.Int(row, 0)),
                                          static_cast<int>(r.Int(row, 1))));
    }
    return absl::OkStatus();
  }));
  if (!sequence_found) return SequenceNotFoundError(id);
  return frames;
}

absl::StatusOr<std::string> PostgresStore::ReadFrame(const std::string& id,
                                                     int64_t index) const {
  TRANSEG_ASSIGN_OR_RETURN(const std::string digest, StoredDigest(id, index));
  if (digest.empty()) return FrameNotStoredError(id, index);
  return blobs_->Get(digest);
}

absl::StatusOr<MaskOutcome> PostgresStore::PutMask(const MaskUpload& mask) {
  TRANSEG_RETURN_IF_ERROR(CheckMaskUpload(mask, max_frame_bytes_));
  const std::string digest = Sha256Hex(mask.png);
  const char* kind = MaskKindName(mask.kind);
  // What the checks need, in one statement: the sequence's size, whether
  // the frame is stored, and the mask stored now.
  absl::Status missing = absl::OkStatus();
  int width = 0;
  int height = 0;
  bool unchanged = false;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec("SELECT s.width, s.height, f.sha256, m.sha256, m.ontology, "
                  "m.author, m.confidence FROM sequences s "
                  "LEFT JOIN frames f ON f.sequence_id = s.id AND f.idx = $2 "
                  "LEFT JOIN label_maps m ON m.sequence_id = s.id AND "
                  "m.idx = $2 AND m.kind = $3 WHERE s.id = $1",
                  {mask.sequence_id, mask.index, kind}));
    missing = absl::OkStatus();
    unchanged = false;
    if (r.rows() == 0) {
      const absl::Status not_found = SequenceNotFoundError(mask.sequence_id);
      missing = MaskError(not_found.code(), mask, not_found.message());
      return absl::OkStatus();
    }
    if (r.IsNull(0, 2)) {
      missing = MaskError(absl::StatusCode::kOutOfRange, mask,
                          "the frame is not stored");
      return absl::OkStatus();
    }
    width = static_cast<int>(r.Int(0, 0));
    height = static_cast<int>(r.Int(0, 1));
    if (!r.IsNull(0, 3)) {
      MaskRecord stored;
      stored.sha256 = r.Text(0, 3);
      stored.ontology = r.Text(0, 4);
      stored.author = r.Text(0, 5);
      stored.confidence = r.Real(0, 6);
      unchanged = SameMask(stored, mask, digest);
    }
    return absl::OkStatus();
  }));
  TRANSEG_RETURN_IF_ERROR(missing);
  if (unchanged) return MaskOutcome::kUnchanged;
  TRANSEG_RETURN_IF_ERROR(CheckMaskImage(mask, width, height));
  // The blob is durable before the row names it (blob_store.h).
  TRANSEG_RETURN_IF_ERROR(blobs_->Put(mask.png).status());
  MaskOutcome outcome = MaskOutcome::kStored;
  TRANSEG_RETURN_IF_ERROR(pool_.Transact([&](PgConnection& conn)
                                             -> absl::Status {
    // Writers of this frame's masks take the frame's row lock, so "was
    // there a mask before" and the upsert see the same state. Frames are
    // never deleted: the frame checked above is still there.
    TRANSEG_RETURN_IF_ERROR(
        conn.Exec("SELECT 1 FROM frames WHERE sequence_id = $1 AND idx = $2 "
                  "FOR NO KEY UPDATE",
                  {mask.sequence_id, mask.index})
            .status());
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult before,
        conn.Exec("SELECT 1 FROM label_maps WHERE sequence_id = $1 AND "
                  "idx = $2 AND kind = $3",
                  {mask.sequence_id, mask.index, kind}));
    TRANSEG_RETURN_IF_ERROR(
        conn.Exec("INSERT INTO label_maps (sequence_id, idx, kind, sha256, "
                  "ontology, author, confidence, size_bytes, stored_ns) "
                  "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) "
                  "ON CONFLICT (sequence_id, kind, idx) DO UPDATE SET "
                  "sha256 = excluded.sha256, ontology = excluded.ontology, "
                  "author = excluded.author, confidence = excluded.confidence, "
                  "size_bytes = excluded.size_bytes, "
                  "stored_ns = excluded.stored_ns",
                  {mask.sequence_id, mask.index, kind, digest, mask.ontology,
                   mask.author, mask.confidence,
                   static_cast<int64_t>(mask.png.size()), NowNs()})
            .status());
    outcome = before.rows() > 0 ? MaskOutcome::kReplaced : MaskOutcome::kStored;
    return absl::OkStatus();
  }));
  return outcome;
}

absl::StatusOr<std::vector<MaskRecord>> PostgresStore::ListMasks(
    const std::string& id, MaskKind kind) const {
  std::vector<MaskRecord> masks;
  bool sequence_found = false;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec("SELECT m.idx, m.sha256, m.ontology, m.author, "
                  "m.confidence, m.size_bytes, m.stored_ns FROM sequences s "
                  "LEFT JOIN label_maps m ON m.sequence_id = s.id AND "
                  "m.kind = $2 WHERE s.id = $1 ORDER BY m.idx",
                  {id, MaskKindName(kind)}));
    masks.clear();
    sequence_found = r.rows() > 0;
    for (int row = 0; row < r.rows(); ++row) {
      if (r.IsNull(row, 0)) continue;
      MaskRecord m;
      m.sequence_id = id;
      m.index = r.Int(row, 0);
      m.kind = kind;
      m.sha256 = r.Text(row, 1);
      m.ontology = r.Text(row, 2);
      m.author = r.Text(row, 3);
      m.confidence = r.Real(row, 4);
      m.size_bytes = r.Int(row, 5);
      m.stored_time_ns = r.Int(row, 6);
      masks.push_back(std::move(m));
    }
    return absl::OkStatus();
  }));
  if (!sequence_found) return SequenceNotFoundError(id);
  return masks;
}

absl::StatusOr<std::string> PostgresStore::ReadMask(const std::string& id,
                                                    int64_t index,
                                                    MaskKind kind) const {
  std::string digest;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec("SELECT sha256 FROM label_maps WHERE sequence_id = $1 AND "
                  "idx = $2 AND kind = $3",
                  {id, index, MaskKindName(kind)}));
    digest = r.rows() == 0 ? "" : r.Text(0, 0);
    return absl::OkStatus();
  }));
  if (digest.empty()) return MaskNotStoredError(id, index, kind);
  return blobs_->Get(digest);
}

absl::Status PostgresStore::PutPicks(int round,
                                     const std::vector<std::string>& sequences,
                                     const std::vector<PickRecord>& picks) {
  TRANSEG_RETURN_IF_ERROR(CheckPicksRound(round));
  // Locked in one order (sorted) by every writer, so that two rounds over
  // overlapping sequences cannot deadlock.
  const std::set<std::string> lock_order(sequences.begin(), sequences.end());
  return pool_.Transact([&](PgConnection& conn) -> absl::Status {
    // The sequence rows' locks serialise writers of the same sequences'
    // picks: one round's delete-then-insert never interleaves with
    // another's.
    std::set<std::string> missing;
    for (const std::string& id : lock_order) {
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          conn.Exec("SELECT 1 FROM sequences WHERE id = $1 FOR NO KEY UPDATE",
                    {id}));
      if (r.rows() == 0) missing.insert(id);
    }
    for (const std::string& id : sequences) {
      if (missing.count(id) > 0) return SequenceNotFoundError(id);
    }
    for (const std::string& id : sequences) {
      TRANSEG_RETURN_IF_ERROR(
          conn.Exec("DELETE FROM picks WHERE sequence_id = $1 AND round = $2",
                    {id, round})
              .status());
    }
    const int64_t now = NowNs();
    for (const PickRecord& pick : picks) {
      TRANSEG_RETURN_IF_ERROR(CheckPickInRound(pick, round, sequences));
      // Inserted only when the frame is stored: one statement for both.
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult inserted,
          conn.Exec("INSERT INTO picks (sequence_id, idx, round, rank, "
                    "diversity, uncertainty, score, strategy, batch_begin, "
                    "batch_end, stored_ns) SELECT $1, $2, $3, $4, $5, $6, "
                    "$7, $8, $9, $10, $11 FROM frames WHERE sequence_id = $1 "
                    "AND idx = $2",
                    {pick.sequence_id, pick.index, pick.round, pick.rank,
                     pick.diversity, pick.uncertainty, pick.score,
                     pick.strategy, pick.batch.begin, pick.batch.end, now}));
      if (inserted.affected_rows() == 0) return PickFrameNotStoredError(pick);
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<std::vector<PickRecord>> PostgresStore::ListPicks(
    const std::string& id) const {
  std::vector<PickRecord> picks;
  bool sequence_found = false;
  TRANSEG_RETURN_IF_ERROR(pool_.Run([&](PgConnection& conn) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r,
        conn.Exec("SELECT p.idx, p.round, p.rank, p.diversity, "
                  "p.uncertainty, p.score, p.strategy, p.batch_begin, "
                  "p.batch_end, p.stored_ns FROM sequences s "
                  "LEFT JOIN picks p ON p.sequence_id = s.id "
                  "WHERE s.id = $1 ORDER BY p.round, p.rank",
                  {id}));
    picks.clear();
    sequence_found = r.rows() > 0;
    for (int row = 0; row < r.rows(); ++row) {
      if (r.IsNull(row, 0)) continue;
      PickRecord p;
      p.sequence_id = id;
      p.index = r.Int(row, 0);
      p.round = static_cast<int>(r.Int(row, 1));
      p.rank = static_cast<int>(r.Int(row, 2));
      p.diversity = r.Real(row, 3);
      p.uncertainty = r.Real(row, 4);
      p.score = r.Real(row, 5);
      p.strategy = r.Text(row, 6);
      p.batch = {r.Int(row, 7), r.Int(row, 8)};
      p.stored_time_ns = r.Int(row, 9);
      picks.push_back(std::move(p));
    }
    return absl::OkStatus();
  }));
  if (!sequence_found) return SequenceNotFoundError(id);
  return picks;
}

}  // namespace

absl::StatusOr<std::unique_ptr<Store>> OpenPostgresStore(
    const PostgresStoreOptions& options) {
  if (options.conninfo.empty()) {
    return absl::InvalidArgumentError("PostgreSQL conninfo is empty");
  }
  if (options.blobs == nullptr) {
    return absl::InvalidArgumentError("PostgreSQL store has no blob store");
  }
  if (options.pool_size < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "PostgreSQL pool_size is ", options.pool_size, "; it must be >= 1"));
  }
  TRANSEG_ASSIGN_OR_RETURN(PgConninfo info,
                           PgConninfo::Parse(options.conninfo));
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<PgConnection> conn,
                           PgConnection::Open(info, options.connect_timeout_s));
  TRANSEG_RETURN_IF_ERROR(MigratePostgresSchema(*conn));
  auto store = std::make_unique<PostgresStore>(options, std::move(info));
  store->pool().Add(std::move(conn));
  return store;
}

}  // namespace transeg::store

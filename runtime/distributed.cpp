#include "runtime/distributed.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "runtime/error.h"

#ifdef VKPOSE_WITH_MPI
// MPI's C interface only: not the deprecated C++ bindings mpi.h would pull in (and need a library for).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace vkp {

namespace {

// Set by MPI launchers in every process they start: Open MPI, then PMIx and PMI (MPICH's Hydra, Slurm).
bool launched_by_mpi() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE"})
    if (std::getenv(name)) return true;
  return false;
}

double timeout_from_environment() {
  const char* text = std::getenv("VKPOSE_MPI_TIMEOUT");
  if (!text || !*text) return 600;
  char* end = nullptr;
  double seconds = std::strtod(text, &end);
  if (*end != '\0' || !(seconds > 0) || seconds > 1e7)
    fail("VKPOSE_MPI_TIMEOUT must be a number of seconds in (0, 1e7], got '{}'", text);
  return seconds;
}

bool finalized = false;

}  // namespace

#ifdef VKPOSE_WITH_MPI

struct World::Mpi {
  MPI_Comm node = MPI_COMM_NULL;
  std::vector<MPI_Request> pending;
};

namespace {

void check_mpi(int code, const char* call, const std::string& what) {
  if (code == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int length = 0;
  MPI_Error_string(code, text, &length);
  fail("{}: {} failed: {}", what, call, std::string(text, size_t(length)));
}

// MPI counts are ints: a larger range is sent as several.
constexpr size_t kMaxCount = size_t(INT_MAX) / 2;

// Starts a sum across the ranks (MPI_Iallreduce, in place) or, with `broadcast`, a broadcast from rank 0 (MPI_Ibcast)
// of `count` values of `type` (`bytes` each), in pieces of at most kMaxCount; the requests join `pending`.
void start_in_pieces(char* data, size_t count, size_t bytes, MPI_Datatype type, bool broadcast,
                     std::vector<MPI_Request>& pending, const std::string& what) {
  for (size_t done = 0; done < count; done += kMaxCount) {
    MPI_Request request;
    const int n = int(std::min(kMaxCount, count - done));
    if (broadcast)
      check_mpi(MPI_Ibcast(data + done * bytes, n, type, 0, MPI_COMM_WORLD, &request), "MPI_Ibcast", what);
    else
      check_mpi(MPI_Iallreduce(MPI_IN_PLACE, data + done * bytes, n, type, MPI_SUM, MPI_COMM_WORLD, &request),
                "MPI_Iallreduce", what);
    pending.push_back(request);
  }
}

// A rank whose collective timed out asks every other rank whether it is alive (kRollCall), and each rank that is
// waiting in MPI itself answers (kAlive), so the message can name the ranks that did not.
constexpr int kRollCallTag = 7101, kAliveTag = 7102;

// Answers the roll calls of ranks that timed out; called wherever this rank polls MPI.
void answer_roll_calls(int rank) {
  int flag = 0;
  MPI_Status status;
  while (MPI_Iprobe(MPI_ANY_SOURCE, kRollCallTag, MPI_COMM_WORLD, &flag, &status) == MPI_SUCCESS && flag) {
    int from = 0;
    MPI_Recv(&from, 1, MPI_INT, status.MPI_SOURCE, kRollCallTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    MPI_Send(&rank, 1, MPI_INT, status.MPI_SOURCE, kAliveTag, MPI_COMM_WORLD);  // one int: sent eagerly
  }
}

// After a timeout: the ranks that do not answer a roll call within `seconds` (those that hang, died, or are busy
// outside MPI), in order. Ranks that timed out too call the roll themselves, which counts as an answer.
std::vector<int> silent_ranks(int rank, int size, double seconds) {
  static std::vector<int> me;  // the send buffers must outlive the sends, which a hung rank never completes
  static std::vector<MPI_Request> sends;
  me.assign(size_t(size), rank);
  sends.assign(size_t(size), MPI_REQUEST_NULL);
  for (int r = 0; r < size; ++r)
    if (r != rank) MPI_Isend(&me[size_t(r)], 1, MPI_INT, r, kRollCallTag, MPI_COMM_WORLD, &sends[size_t(r)]);
  std::vector<bool> heard(size_t(size), false);
  heard[size_t(rank)] = true;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < deadline &&
         std::find(heard.begin(), heard.end(), false) != heard.end()) {
    for (int tag : {kAliveTag, kRollCallTag}) {
      int flag = 0;
      MPI_Status status;
      MPI_Iprobe(MPI_ANY_SOURCE, tag, MPI_COMM_WORLD, &flag, &status);
      if (!flag) continue;
      int from = 0;
      MPI_Recv(&from, 1, MPI_INT, status.MPI_SOURCE, tag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      heard[size_t(status.MPI_SOURCE)] = true;
      if (tag == kRollCallTag) MPI_Send(&rank, 1, MPI_INT, status.MPI_SOURCE, kAliveTag, MPI_COMM_WORLD);
    }
    std::this_thread::yield();
  }
  std::vector<int> silent;
  for (int r = 0; r < size; ++r)
    if (!heard[size_t(r)]) silent.push_back(r);
  return silent;
}

}  // namespace

World::World() : timeout_seconds_(timeout_from_environment()) {
  if (!launched_by_mpi()) return;
  int provided = 0;
  // One thread (the host loop of the step) makes every MPI call.
  if (MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS)
    fail("MPI_Init_thread failed (the process was started by an MPI launcher)");
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  mpi_ = std::make_unique<Mpi>();
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
  check_mpi(MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &mpi_->node),
            "MPI_Comm_split_type", "finding the ranks of this node");
  MPI_Comm_rank(mpi_->node, &local_rank_);
  MPI_Comm_size(mpi_->node, &local_size_);
}

World::~World() = default;

bool World::built_with_mpi() { return true; }

void World::finalize() {
  World& w = get();
  if (!w.mpi_ || finalized) return;
  finalized = true;
  if (w.mpi_->node != MPI_COMM_NULL) MPI_Comm_free(&w.mpi_->node);
  MPI_Finalize();
}

void World::abort(int status) {
  std::fflush(stdout);
  std::fflush(stderr);
  if (mpi_ && size_ > 1 && !finalized) MPI_Abort(MPI_COMM_WORLD, status);
  std::exit(status);
}

void World::start_sum(float* data, size_t count) {
  if (!mpi_ || size_ == 1) return;
  start_in_pieces(reinterpret_cast<char*>(data), count, sizeof(float), MPI_FLOAT, false, mpi_->pending,
                  label() + ": starting a gradient all-reduce");
}

void World::progress() {
  if (!mpi_) return;
  answer_roll_calls(rank_);
  if (mpi_->pending.empty()) return;
  int done = 0;
  MPI_Testall(int(mpi_->pending.size()), mpi_->pending.data(), &done, MPI_STATUSES_IGNORE);
  if (done) mpi_->pending.clear();
}

void World::finish(const std::string& what) {
  if (!mpi_) return;
  // Polls instead of blocking in MPI_Waitall, to keep a deadline. Every poll moves the transfers on (Open MPI sends
  // a large message in fragments, each needing a call), so it polls without pause; yielding the core between polls
  // lets lavapipe's threads and the other ranks of an oversubscribed node run. (Sleeping 50 us between polls
  // instead held a 2-rank all-reduce to 0.33 GB/s.)
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds_);
  while (!mpi_->pending.empty()) {
    int done = 0;
    check_mpi(MPI_Testall(int(mpi_->pending.size()), mpi_->pending.data(), &done, MPI_STATUSES_IGNORE),
              "MPI_Testall", label() + ": " + what);
    if (done) {
      mpi_->pending.clear();
      break;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      const double roll_call_s = std::min(5.0, timeout_seconds_);
      const std::vector<int> silent = silent_ranks(rank_, size_, roll_call_s);
      fail("{}: {}: the other ranks did not answer within {:g} s (VKPOSE_MPI_TIMEOUT); {}", label(), what,
           timeout_seconds_,
           silent.empty() ? std::string("every rank answered a roll call, so they wait in different collectives")
                          : fmt::format("rank {} did not answer a roll call within {:g} s (hung, died, or busy "
                                        "outside MPI)",
                                        fmt::join(silent, ", "), roll_call_s));
    }
    answer_roll_calls(rank_);
    std::this_thread::yield();
  }
}

void World::sum(float* data, size_t count, const std::string& what) {
  start_sum(data, count);
  finish(what);
}

void World::sum(double* data, size_t count, const std::string& what) {
  if (!mpi_ || size_ == 1) return;
  start_in_pieces(reinterpret_cast<char*>(data), count, sizeof(double), MPI_DOUBLE, false, mpi_->pending,
                  label() + ": " + what);
  finish(what);
}

void World::broadcast(void* data, size_t bytes, const std::string& what) {
  if (!mpi_ || size_ == 1) return;
  start_in_pieces(static_cast<char*>(data), bytes, 1, MPI_BYTE, true, mpi_->pending, label() + ": " + what);
  finish(what);
}

void World::barrier(const std::string& what) {
  if (!mpi_ || size_ == 1) return;
  MPI_Request request;
  check_mpi(MPI_Ibarrier(MPI_COMM_WORLD, &request), "MPI_Ibarrier", label() + ": " + what);
  mpi_->pending.push_back(request);
  finish(what);
}

std::vector<std::string> World::gather(const std::string& mine, const std::string& what) {
  if (!mpi_ || size_ == 1) return {mine};
  int length = int(mine.size());
  std::vector<int> lengths(static_cast<size_t>(size_));
  MPI_Request request;
  check_mpi(MPI_Igather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, 0, MPI_COMM_WORLD, &request), "MPI_Igather",
            label() + ": " + what);
  mpi_->pending.push_back(request);
  finish(what);
  std::vector<int> offsets(static_cast<size_t>(size_), 0);
  for (size_t r = 1; r < offsets.size(); ++r) offsets[r] = offsets[r - 1] + lengths[r - 1];
  std::string all(root() ? size_t(offsets.back() + lengths.back()) : 0, '\0');
  check_mpi(MPI_Igatherv(mine.data(), length, MPI_CHAR, all.data(), lengths.data(), offsets.data(), MPI_CHAR, 0,
                         MPI_COMM_WORLD, &request),
            "MPI_Igatherv", label() + ": " + what);
  mpi_->pending.push_back(request);
  finish(what);
  std::vector<std::string> out;
  if (root())
    for (size_t r = 0; r < lengths.size(); ++r) out.push_back(all.substr(size_t(offsets[r]), size_t(lengths[r])));
  return out;
}

std::vector<float> World::all_gather(const std::vector<float>& mine, const std::string& what) {
  if (!mpi_ || size_ == 1) return mine;
  if (mine.size() > kMaxCount) fail("{}: {}: {} values are more than one all-gather takes", label(), what, mine.size());
  std::vector<int> counts(static_cast<size_t>(size_)), offsets(static_cast<size_t>(size_), 0);
  int count = int(mine.size());
  MPI_Request request;
  check_mpi(MPI_Iallgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD, &request), "MPI_Iallgather",
            label() + ": " + what);
  mpi_->pending.push_back(request);
  finish(what);
  size_t total = size_t(counts[0]);
  for (size_t r = 1; r < counts.size(); ++r) {
    offsets[r] = offsets[r - 1] + counts[r - 1];
    total += size_t(counts[r]);
  }
  if (total > kMaxCount) fail("{}: {}: {} values are more than one all-gather takes", label(), what, total);
  std::vector<float> all(total);
  check_mpi(MPI_Iallgatherv(mine.data(), count, MPI_FLOAT, all.data(), counts.data(), offsets.data(), MPI_FLOAT,
                            MPI_COMM_WORLD, &request),
            "MPI_Iallgatherv", label() + ": " + what);
  mpi_->pending.push_back(request);
  finish(what);
  return all;
}

int64_t World::first_difference(const std::vector<uint64_t>& values, const std::string& what) {
  if (!mpi_ || size_ == 1) return -1;
  std::vector<uint64_t> low(values), high(values);
  MPI_Request requests[2];
  check_mpi(MPI_Iallreduce(MPI_IN_PLACE, low.data(), int(low.size()), MPI_UINT64_T, MPI_MIN, MPI_COMM_WORLD,
                           &requests[0]),
            "MPI_Iallreduce", label() + ": " + what);
  check_mpi(MPI_Iallreduce(MPI_IN_PLACE, high.data(), int(high.size()), MPI_UINT64_T, MPI_MAX, MPI_COMM_WORLD,
                           &requests[1]),
            "MPI_Iallreduce", label() + ": " + what);
  mpi_->pending.insert(mpi_->pending.end(), requests, requests + 2);
  finish(what);
  for (size_t i = 0; i < values.size(); ++i)
    if (low[i] != high[i]) return int64_t(i);
  return -1;
}

#else  // a build without MPI: always a world of one

struct World::Mpi {};

World::World() : timeout_seconds_(timeout_from_environment()) {
  if (launched_by_mpi())
    std::fprintf(stderr,
                 "vkpose: warning: started by an MPI launcher, but this vkpose was built without MPI (install "
                 "libopenmpi-dev and rebuild): every process trains alone\n");
}
World::~World() = default;
bool World::built_with_mpi() { return false; }
void World::finalize() { finalized = true; }
void World::abort(int status) {
  std::fflush(stdout);
  std::exit(status);
}
void World::start_sum(float*, size_t) {}
void World::progress() {}
void World::finish(const std::string&) {}
void World::sum(float*, size_t, const std::string&) {}
void World::sum(double*, size_t, const std::string&) {}
void World::broadcast(void*, size_t, const std::string&) {}
void World::barrier(const std::string&) {}
std::vector<std::string> World::gather(const std::string& mine, const std::string&) { return {mine}; }
std::vector<float> World::all_gather(const std::vector<float>& mine, const std::string&) { return mine; }
int64_t World::first_difference(const std::vector<uint64_t>&, const std::string&) { return -1; }

#endif

World& World::get() {
  static World world;
  return world;
}

std::string World::label() const { return mpi_ ? fmt::format("rank {} of {}", rank_, size_) : std::string(); }

double World::average(double value, const std::string& what) {
  sum(&value, 1, what);
  return value / size_;
}

}  // namespace vkp

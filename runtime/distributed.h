#pragma once
// The ranks of a data-parallel job. Started by mpirun, every process is one rank with its own Vulkan device and
// MPI (Open MPI) does the transport: shared memory on one node, TCP or InfiniBand between nodes. Started alone, the
// world is one rank and every collective is the identity. vkpose adds deadlines to the collectives, so a rank that
// hangs or died ends the job with a message instead of leaving the others waiting forever.
//
//   World& world = World::get();
//   if (world.root()) save_checkpoint(...);
//   double mean_loss = world.average(loss, "the loss of step 12");
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace vkp {

// How data-parallel training synchronizes the ranks: the gradient all-reduce of a recorded step (CompiledStep),
// BatchNorm's statistics, the parameter check.
struct GradientSyncOptions {
  // Gradients are reduced in buckets of about this many MiB, the last-declared parameters (whose gradients the
  // backward pass finishes first) first.
  double bucket_mb = 25;
  // Start each bucket's all-reduce as soon as the backward pass has written it, while the device computes the rest;
  // off: every bucket after the whole backward pass (the same reductions, so the same bits).
  bool overlap = true;
  // Split the step at the bucket boundaries on one rank too (tests of the split on a single process).
  bool force_split = false;
  // Every this many steps the trainers compare the parameters across ranks (check_parameters_in_sync); 0: never.
  int check_sync_every = 0;
  // BatchNorm on the global batch's statistics (SyncBatchNorm) in the graphs made from now on (Graph's default).
  bool sync_batch_norm = false;
};

class World {
 public:
  // The process's world, set up on first use: MPI is initialized when the process was started by an MPI launcher
  // (and vkpose was built with MPI); otherwise a world of one rank.
  static World& get();
  // Finalizes MPI; main() calls it before it returns.
  static void finalize();

  int rank() const { return rank_; }
  int size() const { return size_; }
  int local_rank() const { return local_rank_; }  // among the ranks on this node
  int local_size() const { return local_size_; }
  bool root() const { return rank_ == 0; }
  bool distributed() const { return size_ > 1; }
  // "rank 1 of 2" (empty when not started by an MPI launcher), for messages.
  std::string label() const;
  static bool built_with_mpi();

  // Seconds a collective waits for the other ranks before it fails (VKPOSE_MPI_TIMEOUT, default 600).
  double timeout_seconds() const { return timeout_seconds_; }
  void set_timeout_seconds(double seconds) { timeout_seconds_ = seconds; }

  GradientSyncOptions gradient_sync;

  // Blocking collectives with the deadline; `what` names the collective in an error.
  void sum(float* data, size_t count, const std::string& what);
  void sum(double* data, size_t count, const std::string& what);
  double average(double value, const std::string& what);
  void broadcast(void* data, size_t bytes, const std::string& what);  // from rank 0
  // Every rank's values, concatenated in rank order, on every rank (the counts may differ).
  std::vector<float> all_gather(const std::vector<float>& mine, const std::string& what);
  // At rank 0 every rank's string in rank order; elsewhere empty.
  std::vector<std::string> gather(const std::string& mine, const std::string& what);
  void barrier(const std::string& what);
  // The index of the first value that differs between ranks (the same count on every rank), or -1.
  int64_t first_difference(const std::vector<uint64_t>& values, const std::string& what);

  // Nonblocking in-place sums: start() them, progress() while doing other work (MPI advances nonblocking
  // collectives only inside MPI calls), finish() waits for all with the deadline.
  void start_sum(float* data, size_t count);
  void progress();
  void finish(const std::string& what);

  // Ends every rank after an error on this one (MPI_Abort); a plain exit in a world of one.
  [[noreturn]] void abort(int status);

 private:
  struct Mpi;  // communicators and pending requests, so that this header needs no mpi.h
  World();
  ~World();

  int rank_ = 0, size_ = 1, local_rank_ = 0, local_size_ = 1;
  double timeout_seconds_ = 600;
  std::unique_ptr<Mpi> mpi_;  // null in a world of one
};

}  // namespace vkp

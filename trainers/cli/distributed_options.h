#pragma once
// The data-parallel options of the training commands (runtime/distributed.h): how a command started by mpirun
// averages its gradients across the ranks. Without mpirun they change nothing.
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "runtime/distributed.h"

namespace vkp::cli {

inline void add_distributed_options(CLI::App& cmd) {
  GradientSyncOptions& sync = World::get().gradient_sync;
  const char* group = "Data-parallel (under mpirun)";
  cmd.add_option("--grad-allreduce-buckets-mb", sync.bucket_mb,
                 "Average the gradients across ranks in buckets of about this many MiB, each started as soon as the "
                 "backward pass has written it")
      ->check(CLI::Range(0.001, 65536.0))
      ->capture_default_str()
      ->group(group);
  cmd.add_flag_callback(
         "--no-overlap", [&sync] { sync.overlap = false; },
         "Start the all-reduces after the whole backward pass instead (the same sums, for comparison)")
      ->group(group);
  cmd.add_flag("--sync-bn", sync.sync_batch_norm,
               "BatchNorm on the statistics of the global batch, averaged across the ranks in the step (default: each "
               "rank's own, as PyTorch's DDP)")
      ->group(group);
  cmd.add_option("--check-sync", sync.check_sync_every,
                 "Every N steps compare the parameters across ranks and fail naming the first that differs (0: never)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str()
      ->group(group);
}

// Under mpirun, one line on how the job splits `global_batch` and averages the gradients.
inline void print_data_parallel(int global_batch) {
  World& world = World::get();
  if (!world.distributed()) return;
  fmt::print("data-parallel: {} ranks, {} samples each per step, gradients averaged in {:g} MiB buckets{}\n",
             world.size(), global_batch / world.size(), world.gradient_sync.bucket_mb,
             world.gradient_sync.overlap ? ", overlapped with the backward pass" : " after the backward pass");
}

}  // namespace vkp::cli

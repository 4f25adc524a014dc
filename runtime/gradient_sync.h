#pragma once
// Where a data-parallel training step splits. The parameter gradients, one buffer in the ParameterStore's layout,
// are averaged across ranks in buckets: contiguous float ranges of that buffer, formed in reverse declaration
// order (the backward pass finishes the last layers' gradients first), each about `bucket_bytes`. A bucket is
// final after the last node that writes into it; its all-reduce can start then, while the device goes on with the
// rest of the backward pass. The optimizer's nodes, from the graph's gradients_complete_at() on, wait for all.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace vkp {

class Graph;
class ParameterStore;

struct GradientBucket {
  uint64_t first_float = 0;  // in the gradient buffer (the range may hold parameters without a gradient)
  uint64_t floats = 0;
  size_t ready_after = 0;        // the last node that writes into the bucket
  std::vector<int> parameters;   // ParameterStore indices, last-declared first
};

struct GradientSyncPlan {
  size_t sync_node = 0;                 // the first node that may read the averaged gradients
  std::vector<GradientBucket> buckets;  // in the order their all-reduces start (by ready_after)
};

// Needs the graph's memory planned (the nodes' byte ranges). Empty buckets when the graph writes no parameter
// gradient or was never marked (no optimizer). Fails naming the node when one at or after the sync point writes a
// gradient, which the all-reduce would miss.
GradientSyncPlan plan_gradient_sync(const Graph& graph, uint64_t bucket_bytes);

// In a data-parallel job: fails naming the first parameter whose values differ between the ranks (they must hold the
// same bits after every step), `when` saying where ("after step 40"). Nothing in a world of one.
void check_parameters_in_sync(const ParameterStore& store, const std::string& when);

}  // namespace vkp

#pragma once
// Evaluation split across the ranks of a data-parallel job: each rank runs every ranks-th batch of an evaluation and
// every rank gets every batch's outputs back, in batch order, to score them as one process would. In a world of one
// it runs every batch.
//
//   std::vector<std::vector<float>> out = sharded_batches(batches, "validation", [&](size_t k) {
//     step.upload(x, batch_inputs(k));
//     step.run();
//     return step.read(y);
//   });
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace vkp {

std::vector<std::vector<float>> sharded_batches(size_t batches, const std::string& what,
                                                const std::function<std::vector<float>(size_t batch)>& run);

}  // namespace vkp

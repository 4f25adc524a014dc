// `vkpose bench ...`: one subcommand per benchmark, each in its own bench_<name>.cpp. Every benchmark warms up,
// repeats, and prints medians; comparisons with other libraries are measured in the same run.
#include <CLI/CLI.hpp>

namespace vkp::cli {

void register_bench_gemm(CLI::App& bench);
void register_bench_render(CLI::App& bench);
void register_bench_resnet50(CLI::App& bench);
void register_bench_vit(CLI::App& bench);
void register_bench_deform(CLI::App& bench);
void register_bench_stpose_encoder(CLI::App& bench);
void register_bench_graph(CLI::App& bench);
void register_bench_rmtrack(CLI::App& bench);
void register_bench_allreduce(CLI::App& bench);
void register_bench_ddp(CLI::App& bench);

void register_bench(CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "Benchmarks (warm-up, repeats, medians)");
  bench->require_subcommand(1);
  register_bench_gemm(*bench);
  register_bench_render(*bench);
  register_bench_resnet50(*bench);
  register_bench_vit(*bench);
  register_bench_deform(*bench);
  register_bench_stpose_encoder(*bench);
  register_bench_graph(*bench);
  register_bench_rmtrack(*bench);
  register_bench_allreduce(*bench);
  register_bench_ddp(*bench);
}

}  // namespace vkp::cli

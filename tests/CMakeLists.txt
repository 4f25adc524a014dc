include(GoogleTest)
file(GLOB_RECURSE VKPOSE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(vkpose_tests ${VKPOSE_TEST_SOURCES} test_main.cpp op_harness.cpp)
target_include_directories(vkpose_tests PRIVATE ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vkpose_tests PRIVATE vkpose_trainers GTest::gtest Eigen3::Eigen)

# Every test runs with the Khronos validation layer; a validation error fails the test (see test_main.cpp).
gtest_discover_tests(vkpose_tests PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1" DISCOVERY_TIMEOUT 60)
# The op harness again, each variant as one process (one device, pipelines reused across cases):
# - with the GPU kernel variants (shared-memory tiles, subgroup reductions) forced, so they are checked on
#   lavapipe too;
# - with 128-bit vectors, where lavapipe reports subgroup size 4 instead of 8, for both variants;
# - the paths lavapipe would not take by itself: staging copies instead of mapped memory, and pre-allocated
#   descriptor sets instead of push descriptors.
function(vkpose_variant_test name filter environment)
  add_test(NAME ${name} COMMAND vkpose_tests --gtest_filter=${filter} --gtest_brief=1)
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;${environment}")
endfunction()
vkpose_variant_test(variant.gpu_kernels "Ops/*" "VKPOSE_KERNEL_PROFILE=gpu")
vkpose_variant_test(variant.subgroup4 "Ops/*" "LP_NATIVE_VECTOR_WIDTH=128")
vkpose_variant_test(variant.gpu_kernels_subgroup4 "Ops/*" "LP_NATIVE_VECTOR_WIDTH=128;VKPOSE_KERNEL_PROFILE=gpu")
# - the CPU kernels that read operands as texels where the device can, with storage buffers instead (the families
#   with texel variants: the GEMM, convolutions, batch and layer norm, attention, sums, strided copies, eltwise).
set(texel_families "Ops/*matmul*:Ops/*linear*:Ops/*conv*:Ops/*batch_norm*:Ops/*attention*:Ops/*layer_norm*")
string(APPEND texel_families ":Ops/*/sum_*:Ops/*/mean_*:Ops/*permute*:Ops/*transpose*:Ops/*unbind*:Ops/*slice*")
string(APPEND texel_families ":Ops/*concat*:Ops/*/add_*:Ops/*/sub_*:Ops/*/mul*:Ops/*/div_*:Ops/*elu*:Ops/*sigmoid*")
string(APPEND texel_families ":Ops/*tanh*:Ops/*scale*")
vkpose_variant_test(variant.storage_buffer_operands "${texel_families}" "VKPOSE_TEXEL_OPERANDS=0")
vkpose_variant_test(variant.staging_and_descriptor_sets "CompiledStep*:Graph*:Mlp*:Optim*:Checkpoint*"
                    "VKPOSE_FORCE_STAGING=1;VKPOSE_NO_PUSH_DESCRIPTORS=1")
# Data-parallel training under `mpirun -np 2` (tests/distributed): two ranks on one node, oversubscribed on a
# 2-core machine, as root in CI (Open MPI refuses root without its two allow-root variables).
if(VKPOSE_WITH_MPI)
  add_executable(vkpose_ddp_tests distributed/ddp_ranks.cpp)
  target_include_directories(vkpose_ddp_tests PRIVATE ${CMAKE_SOURCE_DIR})
  target_link_libraries(vkpose_ddp_tests PRIVATE vkpose_trainers GTest::gtest)
  set(VKPOSE_MPI_ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1")
  add_test(NAME ddp.ranks COMMAND ${MPIEXEC_EXECUTABLE} -np 2 $<TARGET_FILE:vkpose_ddp_tests>)
  set_tests_properties(ddp.ranks PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;${VKPOSE_MPI_ENVIRONMENT}" COST 30
                                            TIMEOUT 600)
  # The same with staging copies instead of mapped memory (the path of discrete GPUs without resizable BAR).
  add_test(NAME ddp.ranks_staging COMMAND ${MPIEXEC_EXECUTABLE} -np 2 $<TARGET_FILE:vkpose_ddp_tests>)
  set_tests_properties(ddp.ranks_staging PROPERTIES
                       ENVIRONMENT "VKPOSE_VALIDATION=1;VKPOSE_FORCE_STAGING=1;${VKPOSE_MPI_ENVIRONMENT}" COST 30
                       TIMEOUT 600)
  # The command line under mpirun: each rank's device, one output stream, a killed rank, a hung one.
  add_test(NAME ddp.cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/distributed/cli_ranks.sh $<TARGET_FILE:vkpose_cli>
                                ${MPIEXEC_EXECUTABLE} ddp_cli)
  set_tests_properties(ddp.cli PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;${VKPOSE_MPI_ENVIRONMENT}" COST 60
                                          TIMEOUT 600)
  # RMTrack (the renderer in each rank's step) on two ranks with --sync-bn against one rank at the same global batch.
  add_test(NAME ddp.rmtrack COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/distributed/rmtrack_ranks.sh
                                    $<TARGET_FILE:vkpose_cli> ${MPIEXEC_EXECUTABLE} ddp_rmtrack)
  set_tests_properties(ddp.rmtrack PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;${VKPOSE_MPI_ENVIRONMENT}"
                                              COST 60 TIMEOUT 600)
  # PoseLecTr, STPose and the event-pose transformer (ResNet50 with BatchNorm) on two ranks with --sync-bn against
  # one rank at the same global batch.
  add_test(NAME ddp.trainers COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/distributed/trainers_ranks.sh
                                     $<TARGET_FILE:vkpose_cli> ${MPIEXEC_EXECUTABLE} ddp_trainers)
  set_tests_properties(ddp.trainers PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1;${VKPOSE_MPI_ENVIRONMENT}"
                                                COST 200 TIMEOUT 900)
endif()
# vkpose against PyTorch/torchvision on resnet50 and vgg19 (forward, one training step's gradients), through `vkpose
# run` and scripts/export_torchvision_weights.py. Fails, never skips, without python3-torch (scripts/setup.sh).
# Debian's interpreter first: that is where python3-torch installs (a pyenv python3 may shadow it on PATH).
find_program(VKPOSE_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(VKPOSE_PYTHON python3)
add_test(NAME models.torch_agreement
         COMMAND ${VKPOSE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/models/torch_agreement.py --vkpose $<TARGET_FILE:vkpose_cli>
                 --export ${CMAKE_SOURCE_DIR}/scripts/export_torchvision_weights.py)
set_tests_properties(models.torch_agreement PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1" TIMEOUT 600)
# scripts/pose_signal.py: its PLY reader on models vkpose writes, and closed-form displacements (numpy only).
add_test(NAME scripts.pose_signal
         COMMAND ${VKPOSE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/pose_signal_test.py --vkpose $<TARGET_FILE:vkpose_cli>
                 --out pose_signal_test)
set_tests_properties(scripts.pose_signal PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1")
# The command-line tests. Each script runs under cli_test.sh: bash with errexit and pipefail, so a vkpose that fails
# in `vkpose ... | tee f && grep ... f` fails the test; an expected failure is `exits_with 1 vkpose ... 2> err`.
# The validation layer is on, and vkpose exits 3 after any validation error, so one fails the test too.
function(vkpose_cli_test name script)
  add_test(NAME ${name} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh "${script}")
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "VKPOSE_VALIDATION=1")
endfunction()
# `vkpose synth sequence --plain-objects` writes the old one-colour box (12 triangles); without it the box is
# subdivided for its surface pattern.
vkpose_cli_test(cli.synth_plain_objects
                "rm -rf plain_objects && $<TARGET_FILE:vkpose_cli> synth sequence --out plain_objects/plain --objects 2 --frames 1 --size 64x48 --plain-objects && $<TARGET_FILE:vkpose_cli> synth sequence --out plain_objects/patterned --objects 2 --frames 1 --size 64x48 && grep -a -q '^element face 12$' plain_objects/plain/models/obj_000002.ply && grep -a -q '^element face 3072$' plain_objects/patterned/models/obj_000002.ply")
# `vkpose sweep` end to end over `train mlp`: 4 points run, ranked by final loss; the second sweep reuses all 4.
vkpose_cli_test(cli.sweep_mlp
                "rm -rf sweep_mlp && $<TARGET_FILE:vkpose_cli> sweep --grid lr=0.01,0.001 --grid hidden=8,16 --metric final_loss --out sweep_mlp -- train mlp --steps 30 && $<TARGET_FILE:vkpose_cli> sweep --grid lr=0.01,0.001 --grid hidden=8,16 --metric final_loss --out sweep_mlp -- train mlp --steps 30 | tee sweep_mlp/second.txt && grep -q '4 run(s), 4 reused, 0 failed' sweep_mlp/second.txt")
# `vkpose train camera-pose` end to end on a small synthetic scene, VGG19 fine-tuned first: the table, and the model
# file holding the fine-tuned VGG19 next to the LSA and both regressors (in the safetensors header).
vkpose_cli_test(cli.camera_pose_finetune
                "rm -rf camera_pose_ft && $<TARGET_FILE:vkpose_cli> synth landmarks --out camera_pose_ft --frames 12 --train-sequences 1 --test-sequences 1 --size 96x64 && $<TARGET_FILE:vkpose_cli> train camera-pose --data camera_pose_ft --demo --image-size 32 --epochs 3 --vgg-finetune-epochs 2 --model camera_pose_ft/model.safetensors | tee camera_pose_ft/report.txt && grep -q 'vgg19 fine-tuning epoch   2' camera_pose_ft/report.txt && grep -q 'training-set mean pose' camera_pose_ft/report.txt && head -c 20000 camera_pose_ft/model.safetensors > camera_pose_ft/header.bin && grep -a -q 'vgg19.features.0.weight' camera_pose_ft/header.bin && grep -a -q 'lsa.basis' camera_pose_ft/header.bin")
# `vkpose train rmtrack` with DeepIM's flow loss, FlowNetS-sized stem kernels, the cost-volume stem and the pose head
# on the patch tokens, then `vkpose track` with the flow solver: the flow loss is reported next to predicting no
# flow, the validation scores the flow solvers, and the tracker rebuilds that model and fits its poses to the flow.
vkpose_cli_test(cli.rmtrack_flow
                "rm -rf rmtrack_flow && $<TARGET_FILE:vkpose_cli> synth sequence --out rmtrack_flow --split test --objects 6 --frames 6 --size 160x120 && $<TARGET_FILE:vkpose_cli> synth sequence --out rmtrack_flow --split train --objects 6 --frames 8 --size 160x120 && $<TARGET_FILE:vkpose_cli> train rmtrack --dataset rmtrack_flow --depth 1 --width 64 --input-size 32 --steps 4 --batch 2 --flow-loss-weight 1 --stem-kernels 5 3 3 --correlation 2 --pose-head patches --val-split test --val-scenes 0 --val-frames 4 --val-every 4 --checkpoint rmtrack_flow/m.ckpt | tee rmtrack_flow/train.txt && grep -q 'predicting no flow' rmtrack_flow/train.txt && grep -q 'kernels 5-3-3; cost volume +-2' rmtrack_flow/train.txt && grep -q 'pose head on the patch tokens' rmtrack_flow/train.txt && grep -q 'with the flow-pnp solver: ADD' rmtrack_flow/train.txt && $<TARGET_FILE:vkpose_cli> track --dataset rmtrack_flow --split test --scene 0 --weights rmtrack_flow/m.ckpt --solver flow --no-overlays --out rmtrack_flow/track | tee rmtrack_flow/track.txt && grep -q 'pose from the flow head by PnP' rmtrack_flow/track.txt && test $(wc -l < rmtrack_flow/track/rmtrack_rmtrack_flow-test.csv) -eq 7")
# `vkpose fit-colours`: the patterned drill's frames with the one-colour drill's model; the colours fitted to the
# even frames must match the odd ones better than the model's own (the RMS difference drops by a fifth at least),
# the written PLY has them, and --frames 1 is refused.
vkpose_cli_test(cli.fit_colours
                "rm -rf fit_colours && $<TARGET_FILE:vkpose_cli> synth sequence --out fit_colours/frames --split test --objects 6 --frames 8 --size 160x120 && $<TARGET_FILE:vkpose_cli> synth sequence --out fit_colours/plain --split test --objects 6 --frames 1 --size 160x120 --plain-objects && cp fit_colours/plain/models/* fit_colours/frames/models/ && $<TARGET_FILE:vkpose_cli> fit-colours --dataset fit_colours/frames --split test --iterations 60 --batch 4 --render-px 48 --out fit_colours/fitted.ply | tee fit_colours/fit.txt && sed -n 's/.*check frames \\([0-9.]*\\) with .*, \\([0-9.]*\\) with the fitted.*/\\1 \\2/p' fit_colours/fit.txt > fit_colours/rms.txt && test -s fit_colours/rms.txt && awk '{ exit !($2 < 0.8 * $1) }' fit_colours/rms.txt && grep -a -q 'property uchar red' fit_colours/fitted.ply && grep -q 'fitted on 4 frames, checked on 4' fit_colours/fit.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> fit-colours --dataset fit_colours/frames --split test --frames 1 --out fit_colours/none.ply")
# `vkpose track --align` with --compare and --starts: the table has a row for the network + alignment, each alone
# and the held pose, each over the two starts; the alignment by the renderer's gradient alone; --iterations 0
# without --align, --compare without both, and an unknown --align-by are refused.
vkpose_cli_test(cli.track_align
                "rm -rf track_align && $<TARGET_FILE:vkpose_cli> synth sequence --out track_align --split test --objects 6 --frames 8 --size 320x240 && $<TARGET_FILE:vkpose_cli> train rmtrack --dataset track_align --split test --depth 1 --width 64 --input-size 32 --steps 2 --batch 2 --checkpoint track_align/m.ckpt && $<TARGET_FILE:vkpose_cli> track --dataset track_align --split test --scene 0 --weights track_align/m.ckpt --iterations 1 --align 2 --compare --starts 2 --no-overlays --out track_align/track | tee track_align/track.txt && grep -q '2 start(s), seeds 0-1' track_align/track.txt && grep -q '^RMTrack + alignment ' track_align/track.txt && grep -q '^RMTrack alone ' track_align/track.txt && grep -q '^alignment alone ' track_align/track.txt && grep -q '^initial pose held ' track_align/track.txt && test $(grep -c ' from start [01]: ADD' track_align/track.txt) -eq 6 && $<TARGET_FILE:vkpose_cli> track --dataset track_align --split test --scene 0 --weights track_align/m.ckpt --iterations 0 --align 4 --align-by render-gradient --align-depth-weight 0.1 --no-overlays --out track_align/gradient | tee track_align/gradient.txt && grep -q 'then 4 iteration(s) of alignment by gradient through the renderer, with depth (weight 0.1)' track_align/gradient.txt && grep -q '^alignment alone ' track_align/gradient.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> track --dataset track_align --split test --scene 0 --weights track_align/m.ckpt --align-by nonsense --out track_align/none && exits_with 1 $<TARGET_FILE:vkpose_cli> track --dataset track_align --split test --scene 0 --weights track_align/m.ckpt --iterations 0 --out track_align/none 2> track_align/err.txt && grep -q 'needs --align' track_align/err.txt && exits_with 1 $<TARGET_FILE:vkpose_cli> track --dataset track_align --split test --scene 0 --weights track_align/m.ckpt --compare --out track_align/none 2> track_align/err2.txt && grep -q 'needs both --iterations and --align' track_align/err2.txt && exits_with 1 $<TARGET_FILE:vkpose_cli> track --dataset track_align --split test --scene 0 --weights track_align/m.ckpt --align 2 --align-depth-weight 0.1 --out track_align/none 2> track_align/err3.txt && grep -q 'not of the flow alignment' track_align/err3.txt")
# scripts/device_check.sh --quick on lavapipe, so the script is known to work before a GPU machine runs it: every
# step succeeds and its figures land in the results file.
vkpose_cli_test(scripts.device_check_quick
                "rm -rf device_check && VKPOSE_BIN_DIR=$<TARGET_FILE_DIR:vkpose_cli> bash ${CMAKE_SOURCE_DIR}/scripts/device_check.sh --quick --no-build --results device_check/results.txt && grep -q ' 0 step(s) failed or skipped' device_check/results.txt && grep -q '^-- op harness, gpu kernels: ok' device_check/results.txt && grep -q '^-- op harness, cpu kernels: ok' device_check/results.txt && grep -q '^96x96x96 .*A B^T' device_check/results.txt && grep -q '^vkpose training step: .*first run' device_check/results.txt && grep -q '^training step (render' device_check/results.txt && grep -q '^-- train rmtrack: ok' device_check/results.txt && grep -q '^-- track: ok' device_check/results.txt && exits_with 2 bash ${CMAKE_SOURCE_DIR}/scripts/device_check.sh --no-such-flag")
# `vkpose synth rgbd-sequence` + `vkpose label` end to end: a small sequence labelled from its first frame and
# scored against its ground truth (the table's last row is the bundle adjustment; errors.csv: 24 frames x 3 stages).
vkpose_cli_test(cli.label_sequence
                "rm -rf label_seq && $<TARGET_FILE:vkpose_cli> synth rgbd-sequence --out label_seq --frames 24 --size 320x240 --arc-deg 10 && $<TARGET_FILE:vkpose_cli> label label_seq/test/000000 --first-frame label_seq/test/000000/scene_gt_0.json --gt label_seq/test/000000/scene_gt.json --out label_seq/labels --loop-min-gap 10 --errors-csv label_seq/errors.csv | tee label_seq/report.txt && grep -q '^+ bundle adjustment' label_seq/report.txt && test -f label_seq/labels/scene_gt_info.json && test $(grep -c '^+ bundle adjustment,' label_seq/errors.csv) -eq 24 && test $(wc -l < label_seq/errors.csv) -eq 73")
# Per-frame errors need the ground truth: asking for them without --gt is an error (status 1) that says so.
vkpose_cli_test(cli.label_errors_csv_needs_gt
                "exits_with 1 $<TARGET_FILE:vkpose_cli> label no_scene --first-frame no_gt.json --out no_out --errors-csv e.csv 2> label_errors_csv_needs_gt.txt && grep -q -e '--errors-csv e.csv needs --gt' label_errors_csv_needs_gt.txt")
# A validation error fails a run that otherwise succeeds: with VKPOSE_TEST_INJECT_VALIDATION_ERROR=1 the device sends
# one error-severity message through its messenger (runtime/device.cpp); `train mlp` still trains, prints its loss
# and exits 3 with the count. Without the hook the same run exits 0.
vkpose_cli_test(cli.validation_error_fails
                "rm -rf validation_error && mkdir validation_error && $<TARGET_FILE:vkpose_cli> train mlp --steps 2 > validation_error/clean.txt && exits_with 3 env VKPOSE_TEST_INJECT_VALIDATION_ERROR=1 $<TARGET_FILE:vkpose_cli> train mlp --steps 2 > validation_error/out.txt 2> validation_error/err.txt && grep -q '^loss: ' validation_error/out.txt && grep -q '^vkpose: 1 Vulkan validation error(s)$' validation_error/err.txt")
# `vkpose synth bop --instances-per-object 2`, then `vkpose eval bop --min-visib 0.1` on a results CSV without the
# header line (as the BOP toolkit reads it): two instances of each of two objects per image, the instances under
# 10% visible reported as ignored; a malformed first line is refused naming the file and line 1.
vkpose_cli_test(cli.eval_bop_multi_instance
                "rm -rf eval_multi && mkdir eval_multi && $<TARGET_FILE:vkpose_cli> synth bop --out eval_multi/bop --splits test --images 2 --objects 2,6 --objects-per-image 2 --instances-per-object 2 --size 128x96 && test $(sed -n 2p eval_multi/bop/test/000000/scene_gt.json | grep -o obj_id | wc -l) -eq 4 && printf '0,0,2,1.0,1 0 0 0 1 0 0 0 1,0 0 500,-1\\n' > eval_multi/r.csv && $<TARGET_FILE:vkpose_cli> eval bop --dataset eval_multi/bop --results eval_multi/r.csv --min-visib 0.1 | tee eval_multi/out.txt && grep -q 'instances below visib_fract 0.1 ignored' eval_multi/out.txt && grep -q '^obj_000006 ' eval_multi/out.txt && printf '0,0,2,1.0,1 0 0 0 1 0 0,0 0 500,-1\\n' > eval_multi/bad.csv && exits_with 1 $<TARGET_FILE:vkpose_cli> eval bop --dataset eval_multi/bop --results eval_multi/bad.csv 2> eval_multi/err.txt && grep -q 'bad.csv:1:' eval_multi/err.txt")
# The held-out protocol (issue 28) through the commands: `train poselectr` prints the selected epoch's validation
# line and the test table, and writes val_* and test_* metrics; `train camera-pose` with a garbage dataset_test.txt
# trains every epoch and fails only when it reads the test list after training; `vkpose sweep` refuses to rank by
# a test_* figure before running anything.
vkpose_cli_test(cli.held_out_protocol
                "rm -rf held_out && $<TARGET_FILE:vkpose_cli> synth bop --out held_out/bop --objects 1 6 --images 12 --objects-per-image 2 --size 160x120 && $<TARGET_FILE:vkpose_cli> train poselectr --data held_out/bop --image-size 32 --batch 2 --epochs 1 --steps-per-epoch 2 --metrics held_out/p.json | tee held_out/p.txt && grep -q '^validation (' held_out/p.txt && grep -q '^test (split test; ' held_out/p.txt && grep -q '\"val_add_error_median_d\"' held_out/p.json && grep -q '\"test_add_accuracy\"' held_out/p.json && $<TARGET_FILE:vkpose_cli> synth landmarks --out held_out/cam --frames 12 --train-sequences 1 --test-sequences 1 --size 96x64 && printf 'a\\nb\\n\\nnot a frame line\\n' > held_out/cam/dataset_test.txt && exits_with 1 $<TARGET_FILE:vkpose_cli> train camera-pose --data held_out/cam --demo --image-size 32 --epochs 3 --vgg-finetune-epochs 0 > held_out/cam.txt 2> held_out/cam_err.txt && grep -q '^epoch    3 ' held_out/cam.txt && grep -q 'dataset_test.txt' held_out/cam_err.txt && exits_with 1 $<TARGET_FILE:vkpose_cli> sweep --grid lr=0.01 --metric test_add_accuracy --out held_out/sweep -- train mlp --steps 1 2> held_out/sweep_err.txt && grep -q 'test-split figure' held_out/sweep_err.txt && test ! -e held_out/sweep/lr-0.01.log")
# The layer map is enforced by the build (cmake/layers.cmake): each probe under layering/ is compiled against one
# layer's include root. An upward include fails with "No such file or directory" for exactly that header, and a
# file that includes every layer below its own compiles. The probes are not part of `all`; the test builds them.
function(vkpose_layer_probe name layer)
  add_library(${name} OBJECT EXCLUDE_FROM_ALL layering/${name}.cpp)
  target_include_directories(${name} PRIVATE $<TARGET_PROPERTY:${layer},INCLUDE_DIRECTORIES>)
  target_link_libraries(${name} PRIVATE ${layer})
endfunction()
vkpose_layer_probe(layers_includes_models vkpose_layers)
vkpose_layer_probe(render_includes_data vkpose_render)
vkpose_layer_probe(data_includes_models vkpose_data)
vkpose_layer_probe(models_includes_label vkpose_models)
vkpose_layer_probe(label_includes_trainers vkpose_label)
vkpose_layer_probe(models_includes_every_lower_layer vkpose_models)
set(upward "")
foreach(probe_header layers_includes_models:models/vit.h render_includes_data:data/bop.h data_includes_models:models/vit.h
                     models_includes_label:label/geometry.h label_includes_trainers:trainers/io/checkpoint.h)
  string(REPLACE ":" ";" pair ${probe_header})
  list(GET pair 0 probe)
  list(GET pair 1 header)
  string(APPEND upward "! cmake --build ${CMAKE_BINARY_DIR} --target ${probe} > layer_map/${probe}.txt 2>&1 && grep -q '${header}: No such file or directory' layer_map/${probe}.txt && ")
endforeach()
vkpose_cli_test(build.layer_map
                "rm -rf layer_map && mkdir layer_map && ${upward} cmake --build ${CMAKE_BINARY_DIR} --target models_includes_every_lower_layer")
# `cmake --install` puts the executable in <prefix>/bin and its scripts in <prefix>/share/vkpose/scripts: the
# installed vkpose trains without the source or build tree and finds its benchmark scripts beside itself.
vkpose_cli_test(cli.install
                "rm -rf install_prefix && cmake --install ${CMAKE_BINARY_DIR} --prefix $PWD/install_prefix > /dev/null && test -x install_prefix/bin/vkpose && test -f install_prefix/share/vkpose/scripts/export_torchvision_weights.py && install_prefix/bin/vkpose train mlp --steps 2 | grep -q '^loss: ' && install_prefix/bin/vkpose bench vit --help | grep -q \"$PWD/install_prefix/share/vkpose/scripts/bench_torch_vit.py\"")
# docs/cli.md is every command's --help (scripts/cli_docs.py): stale after any change to an option until regenerated.
add_test(NAME scripts.cli_docs COMMAND ${VKPOSE_PYTHON} ${CMAKE_SOURCE_DIR}/scripts/cli_docs.py --vkpose $<TARGET_FILE:vkpose_cli>
                                       --check ${CMAKE_SOURCE_DIR}/docs/cli.md)
# Out-of-range and non-finite options, and output paths that cannot be written, are refused when the command line is
# parsed (status 105, CLI11's validation error), naming the option, before any work; sizes beyond the renderer or
# the device are refused before any data is generated (status 1); a checkpoint into a missing folder gets the folder.
vkpose_cli_test(cli.hostile_options
                "rm -rf hostile && mkdir hostile && touch hostile/file && exits_with 105 $<TARGET_FILE:vkpose_cli> train rmtrack --dataset hostile/none --depth 0 2> hostile/depth.txt && grep -q -e '--depth' hostile/depth.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> train rmtrack --dataset hostile/none --width -64 --input-size -8 2> hostile/width.txt && grep -q -e '--width' hostile/width.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> synth events --out hostile/events --contrast 0 2> hostile/contrast.txt && grep -q -e '--contrast' hostile/contrast.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> synth sequence --out hostile/seq --seed -1 2> hostile/seed.txt && grep -q -e '--seed' hostile/seed.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> render --mesh hostile/none.ply --pose nan,0,0,0,0,500 --K 500,500,32,24 --out hostile/render 2> hostile/pose.txt && grep -q 'not a finite number' hostile/pose.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> train mlp --steps 1 --checkpoint hostile/file/m.ckpt 2> hostile/ckpt.txt && grep -q -e '--checkpoint' hostile/ckpt.txt && grep -q 'hostile/file' hostile/ckpt.txt && exits_with 105 $<TARGET_FILE:vkpose_cli> eval bop --dataset hostile/none --results hostile/none.csv --out hostile/file/out 2> hostile/out.txt && grep -q -e '--out' hostile/out.txt && exits_with 1 $<TARGET_FILE:vkpose_cli> synth bop --out hostile/big --size 20000x20000 2> hostile/size.txt && grep -q -e \"--size '20000x20000'\" hostile/size.txt && test ! -e hostile/big/train && exits_with 1 $<TARGET_FILE:vkpose_cli> train mlp --batch 30000000 --samples 30000000 2> hostile/batch.txt && grep -q 'storage-buffer range' hostile/batch.txt && $<TARGET_FILE:vkpose_cli> train mlp --steps 2 --checkpoint hostile/new/folder/m.ckpt > /dev/null && test -f hostile/new/folder/m.ckpt")
# The file readers under ASan and UBSan (tests/fuzz/run.sh): their unit tests (those that need no device), the fuzz
# targets' regression inputs replayed, then each target fuzzed with libFuzzer for VKPOSE_FUZZ_SECONDS (20) from its
# seed corpus. Scheduled first (COST), as it runs for minutes.
if(VKPOSE_FUZZ)
  add_test(NAME fuzz.readers COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.sh ${CMAKE_BINARY_DIR}/fuzz)
  set_tests_properties(fuzz.readers PROPERTIES TIMEOUT 1200 COST 10000)
endif()
set_tests_properties(models.torch_agreement PROPERTIES COST 5000)

# vkpose_trainers: everything above the models, by purpose:
#   io/              weight files (safetensors) and checkpoints
#   common/          learning-rate schedules, the validation split carved from the training data, the epoch order
#                    and each rank's share of it
#   rmtrack/         RMTrack's data, its recorded training step, training, leave-one-out evaluation
#   tracking/        the tracking loop and render-and-compare alignment
#   bop_pose/        BOP pose training shared by PoseLecTr and STPose
#   relocalization/  camera pose (VGG19 + LSA) and event-camera pose
#   tools/           running a torchvision model, sweeps, the MLP example, fitting a model's vertex colours
add_library(vkpose_trainers STATIC
  io/checkpoint.cpp
  io/safetensors.cpp
  common/epoch_order.cpp
  common/schedules.cpp
  common/sharded_eval.cpp
  common/validation_split.cpp
  rmtrack/data.cpp
  rmtrack/leave_one_out.cpp
  rmtrack/pipeline.cpp
  rmtrack/train.cpp
  tracking/gradient_align.cpp
  tracking/render_align.cpp
  tracking/track.cpp
  bop_pose/common.cpp
  bop_pose/poselectr.cpp
  bop_pose/stpose.cpp
  relocalization/camera_pose.cpp
  relocalization/event_pose.cpp
  tools/fit_colours.cpp
  tools/mlp_example.cpp
  tools/run_model.cpp
  tools/sweep.cpp)
vkpose_include_root(vkpose_trainers runtime layers render data models label trainers)
target_link_libraries(vkpose_trainers PUBLIC vkpose_models vkpose_label PRIVATE ${OpenCV_LIBS})

# The `vkpose` executable: the command line (cli/: main, one *_command.cpp per command) and the benchmarks
# (bench/: one file per `vkpose bench` subcommand).
add_executable(vkpose_cli
  cli/ablate_command.cpp
  cli/commands.cpp
  cli/eval_command.cpp
  cli/fit_colours_command.cpp
  cli/eval_rmtrack_command.cpp
  cli/label_command.cpp
  cli/main.cpp
  cli/render_command.cpp
  cli/run_command.cpp
  cli/sweep_command.cpp
  cli/synth_command.cpp
  cli/track_command.cpp
  cli/train_camera_pose_command.cpp
  cli/train_event_pose_command.cpp
  cli/train_mlp_command.cpp
  cli/train_poselectr_command.cpp
  cli/train_rmtrack_command.cpp
  cli/train_stpose_command.cpp
  bench/allreduce.cpp
  bench/bench.cpp
  bench/deform.cpp
  bench/gemm.cpp
  bench/graph.cpp
  bench/render.cpp
  bench/resnet50.cpp
  bench/rmtrack.cpp
  bench/stpose.cpp
  bench/support.cpp
  bench/vit.cpp)
set_target_properties(vkpose_cli PROPERTIES OUTPUT_NAME vkpose RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
vkpose_include_root(vkpose_cli runtime layers render data models label trainers)
target_link_libraries(vkpose_cli PRIVATE vkpose_trainers CLI11::CLI11 ${OpenCV_LIBS})
# OpenBLAS only serves `vkpose bench gemm` as the CPU yardstick.
find_library(OPENBLAS_LIB openblas PATHS /usr/lib/x86_64-linux-gnu/openblas-pthread NO_DEFAULT_PATH)
find_path(OPENBLAS_INCLUDE cblas.h PATHS /usr/include/x86_64-linux-gnu/openblas-pthread NO_DEFAULT_PATH)
if(OPENBLAS_LIB AND OPENBLAS_INCLUDE)
  target_compile_definitions(vkpose_cli PRIVATE VKPOSE_HAVE_OPENBLAS=1)
  target_include_directories(vkpose_cli PRIVATE ${OPENBLAS_INCLUDE})
  target_link_libraries(vkpose_cli PRIVATE ${OPENBLAS_LIB})
endif()

# The Python scripts the executable runs (the PyTorch side of the benchmarks) or a user runs beside it (weights
# conversion, the RMTrack reference): copied beside the executable, and installed with it.
set(VKPOSE_SCRIPTS bench_torch.py bench_torch_vit.py export_torchvision_weights.py rmtrack_torch_reference.py)
foreach(script ${VKPOSE_SCRIPTS})
  configure_file(${CMAKE_SOURCE_DIR}/scripts/${script} ${CMAKE_BINARY_DIR}/scripts/${script} COPYONLY)
  list(APPEND VKPOSE_INSTALLED_SCRIPTS ${CMAKE_SOURCE_DIR}/scripts/${script})
endforeach()
include(GNUInstallDirs)
install(TARGETS vkpose_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${VKPOSE_INSTALLED_SCRIPTS} DESTINATION ${CMAKE_INSTALL_DATADIR}/vkpose/scripts)

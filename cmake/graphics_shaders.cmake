# Compiles the graphics-pipeline shaders (*.vert, *.frag) of one folder to SPIR-V headers: shaders/render/graphics/
# mesh.vert -> <build>/graphics_shaders/mesh.vert.h defining spv_mesh_vert. They serve render/graphics_raster.cpp,
# Vulkan's own rasterizer used as a reference and a yardstick; the compute kernels go through shaders.cmake.
function(vkpose_graphics_shaders target shader_dir)
  file(GLOB sources CONFIGURE_DEPENDS ${shader_dir}/*.vert ${shader_dir}/*.frag)
  set(gen_dir ${CMAKE_BINARY_DIR}/graphics_shaders)
  set(headers)
  foreach(src ${sources})
    get_filename_component(name ${src} NAME)
    string(MAKE_C_IDENTIFIER "spv_${name}" symbol)
    set(header ${gen_dir}/${name}.h)
    add_custom_command(
      OUTPUT ${header}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${gen_dir}
      COMMAND ${GLSLANG} --quiet -V --target-env vulkan1.2 --vn ${symbol} -o ${header} ${src}
      DEPENDS ${src}
      COMMENT "glslang ${name}"
      VERBATIM)
    list(APPEND headers ${header})
  endforeach()
  add_custom_target(${target} DEPENDS ${headers})
  set(${target}_DIR ${gen_dir} PARENT_SCOPE)
endfunction()

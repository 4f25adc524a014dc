# The layer map, enforced by the compiler: runtime -> layers -> render -> data -> models / label -> trainers.
# Each library sees, as its one include root, a folder of links to its own source folder and those of the layers
# below it (<build>/include_roots/<target>/runtime -> <source>/runtime, ...). An upward include such as
# `#include "models/vit.h"` in layers/ then fails to compile: "models/vit.h: No such file or directory".
# Usage: vkpose_include_root(<target> <folder>...), the folders being the target's own and every one below it.
function(vkpose_include_root target)
  set(root ${CMAKE_BINARY_DIR}/include_roots/${target})
  file(MAKE_DIRECTORY ${root})
  foreach(folder ${ARGN})
    if(NOT IS_SYMLINK ${root}/${folder})
      file(CREATE_LINK ${CMAKE_SOURCE_DIR}/${folder} ${root}/${folder} SYMBOLIC)
    endif()
  endforeach()
  target_include_directories(${target} PRIVATE ${root})
endfunction()

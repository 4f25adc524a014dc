// A layering probe (tests/CMakeLists.txt, test build.layer_map): label/ may not see trainers/: this must not compile against vkpose_label's include root.
#include "trainers/io/checkpoint.h"

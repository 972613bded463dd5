# find_package(trolley) — the trolley client library, relocatable (paths relative to this file,
# <prefix>/lib/cmake/trolley/). Targets:
#   trolley::trolley         the shared library (libtrolley.so), headers trolley/trolley.h(pp)
#   trolley::trolley_static  the static library (libtrolley.a) with its system libraries
get_filename_component(_trolley_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)

if(NOT TARGET trolley::trolley)
  add_library(trolley::trolley SHARED IMPORTED)
  set_target_properties(trolley::trolley PROPERTIES
    IMPORTED_LOCATION "${_trolley_prefix}/lib/libtrolley.so"
    IMPORTED_SONAME "libtrolley.so.0"
    INTERFACE_INCLUDE_DIRECTORIES "${_trolley_prefix}/include")
endif()

if(NOT TARGET trolley::trolley_static AND EXISTS "${_trolley_prefix}/lib/libtrolley.a")
  find_package(Threads REQUIRED)
  add_library(trolley::trolley_static STATIC IMPORTED)
  set_target_properties(trolley::trolley_static PROPERTIES
    IMPORTED_LOCATION "${_trolley_prefix}/lib/libtrolley.a"
    INTERFACE_INCLUDE_DIRECTORIES "${_trolley_prefix}/include"
    INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS};m")
endif()

set(trolley_INCLUDE_DIRS "${_trolley_prefix}/include")
set(trolley_LIBRARIES trolley::trolley)
set(trolley_FOUND TRUE)
unset(_trolley_prefix)

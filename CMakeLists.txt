cmake_minimum_required(VERSION 3.18)
project(rt VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

option(RT_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
if(RT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(OpenCL REQUIRED)
find_package(PNG REQUIRED)
find_package(Threads REQUIRED)

# The kernel sources are read at run time (the same files rtcl builds), from
# RT_KERNEL_DIR in the environment, else the install location, else the source tree.
set(RT_KERNEL_INSTALL_DIR ${CMAKE_INSTALL_PREFIX}/share/rt/kernels)

file(GLOB RT_LIB_SOURCES CONFIGURE_DEPENDS
  host/util/*.c host/scene/*.c host/accel/*.c host/pack/*.c host/cl/*.c host/image/*.c host/api/*.c)

add_library(rt_objects OBJECT ${RT_LIB_SOURCES})
target_include_directories(rt_objects PUBLIC host kernels ${OpenCL_INCLUDE_DIRS} ${PNG_INCLUDE_DIRS})
target_compile_definitions(rt_objects PUBLIC
  CL_TARGET_OPENCL_VERSION=120
  RT_KERNEL_SOURCE_DIR="${CMAKE_SOURCE_DIR}/kernels"
  RT_KERNEL_INSTALL_DIR="${RT_KERNEL_INSTALL_DIR}")

set(RT_LIB_DEPS ${OpenCL_LIBRARIES} ${PNG_LIBRARIES} Threads::Threads m)

add_library(rt_static STATIC $<TARGET_OBJECTS:rt_objects>)
set_target_properties(rt_static PROPERTIES OUTPUT_NAME rt)
target_include_directories(rt_static PUBLIC host kernels)
target_link_libraries(rt_static PUBLIC ${RT_LIB_DEPS})

add_library(rt_shared SHARED $<TARGET_OBJECTS:rt_objects>)
set_target_properties(rt_shared PROPERTIES OUTPUT_NAME rt)
target_link_libraries(rt_shared PUBLIC ${RT_LIB_DEPS})

file(GLOB RT_APP_SOURCES CONFIGURE_DEPENDS host/app/*.c)
add_executable(rt ${RT_APP_SOURCES})
target_link_libraries(rt PRIVATE rt_static)

# Interactive preview: built when GLFW and OpenGL are found.
find_package(OpenGL QUIET)
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(GLFW QUIET glfw3)
endif()
file(GLOB RT_VIEW_SOURCES CONFIGURE_DEPENDS host/view/*.c)
if(GLFW_FOUND AND OPENGL_FOUND AND RT_VIEW_SOURCES)
  target_sources(rt PRIVATE ${RT_VIEW_SOURCES})
  target_compile_definitions(rt PRIVATE RT_HAVE_VIEW=1)
  target_include_directories(rt PRIVATE ${GLFW_INCLUDE_DIRS})
  target_link_libraries(rt PRIVATE ${GLFW_LIBRARIES} OpenGL::GL)
endif()

# C unit tests: one executable per tests/c/test_*.c
enable_testing()
file(GLOB RT_C_TESTS CONFIGURE_DEPENDS tests/c/test_*.c)
foreach(src ${RT_C_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE rt_static)
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endforeach()

include(GNUInstallDirs)
install(TARGETS rt RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# librt goes into lib/rt/, never next to glibc's librt: -lrt elsewhere must keep finding glibc's.
install(TARGETS rt_static rt_shared
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}/rt LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/rt)
install(DIRECTORY kernels/ DESTINATION share/rt/kernels FILES_MATCHING PATTERN "*.cl" PATTERN "*.h")
# The generic and bucket kernel programs into the installing user's cache, from the installed
# kernels, so the first render never waits for a compiler (README: Layout).
install(CODE "
  if(NOT \"\$ENV{RT_SKIP_WARM_CACHE}\")
    set(_rt \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}/rt\")
    message(STATUS \"rt --warm-cache\")
    set(ENV{RT_KERNEL_DIR} \"\${CMAKE_INSTALL_PREFIX}/share/rt/kernels\")
    execute_process(COMMAND \"\${_rt}\" --warm-cache RESULT_VARIABLE _r)
    if(NOT _r EQUAL 0)
      message(WARNING \"rt --warm-cache failed (\${_r}): the first render will build its kernel\")
    endif()
  endif()")

# rtcl (Python) with librt and the kernels inside the package, so it imports
# from anywhere: into the wheel under `pip install .` (scikit-build-core sets
# SKBUILD), else into RT_PYTHON_DIR (add that directory to PYTHONPATH).
set(RT_PYTHON_DIR ${CMAKE_INSTALL_LIBDIR}/rt/python CACHE PATH "where cmake --install puts the rtcl package")
if(SKBUILD)
  set(RT_RTCL_DEST rtcl)
else()
  set(RT_RTCL_DEST ${RT_PYTHON_DIR}/rtcl)
  install(DIRECTORY python/rtcl/ DESTINATION ${RT_RTCL_DEST} COMPONENT python
    FILES_MATCHING PATTERN "*.py" PATTERN "py.typed" PATTERN "__pycache__" EXCLUDE)
endif()
install(TARGETS rt_shared LIBRARY DESTINATION ${RT_RTCL_DEST}/lib COMPONENT python)
install(DIRECTORY kernels/ DESTINATION ${RT_RTCL_DEST}/kernels COMPONENT python
  FILES_MATCHING PATTERN "*.cl" PATTERN "*.h")

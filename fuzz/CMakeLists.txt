# libFuzzer targets (clang only): the ROS-free readers and the extraction stage, built from the
# core and simulator sources directly with ASan + UBSan + libFuzzer instrumentation, and the
# message conversions when the catkin workspace's generated message headers are given.
#   cmake -S fuzz -B .ws/fuzz -DCMAKE_CXX_COMPILER=clang++ [-DMIRROR_MOCAP_MSG_INCLUDE_DIR=.ws/devel/include]
# scripts/fuzz builds and runs them.
cmake_minimum_required(VERSION 3.16)
project(mirror_mocap_fuzz CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()

get_filename_component(repo "${PROJECT_SOURCE_DIR}/.." REALPATH)
set(MIRROR_MOCAP_MSG_INCLUDE_DIR "" CACHE PATH "catkin devel/include holding mirror_mocap's generated message headers")

find_package(Eigen3 REQUIRED)
# The components of the package's core and simulator (the simulator encodes JPEG); the footage
# readers of src/video are not fuzzed.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
# The YAML readers parse with yaml-cpp (Debian's build: the parser itself is not instrumented, the
# package's readers around it are).
find_package(yaml-cpp REQUIRED)

# Stop at the first sanitizer report (a report is a failed run, not a warning).
set(sanitizers -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
set(warnings -Wall -Wextra -Wpedantic -Werror)

file(GLOB core_sources CONFIGURE_DEPENDS "${repo}/src/core/*.cpp" "${repo}/src/offline/*.cpp")
file(GLOB sim_sources CONFIGURE_DEPENDS "${repo}/src/sim/*.cpp")
add_library(fuzz_core STATIC ${core_sources} ${sim_sources})
target_include_directories(fuzz_core PUBLIC "${repo}/include")
# Highway's foreach_target includes extraction's SIMD file again by its path from the repository.
target_include_directories(fuzz_core PRIVATE "${repo}")
target_include_directories(fuzz_core SYSTEM PUBLIC ${EIGEN3_INCLUDE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(fuzz_core PUBLIC ${OpenCV_LIBS} yaml-cpp)
target_compile_options(fuzz_core PUBLIC ${sanitizers} PRIVATE -fsanitize=fuzzer-no-link ${warnings})
target_link_options(fuzz_core PUBLIC ${sanitizers})
target_compile_definitions(fuzz_core PUBLIC MIRROR_MOCAP_SOURCE_DIR="${repo}")

foreach(target fuzz_extraction fuzz_c3d fuzz_yaml)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} fuzz_core)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer ${warnings})
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()

# Writes the seed corpora that need the simulator (a rendered frame, a layout, a small C3D).
add_executable(make_fuzz_seeds make_fuzz_seeds.cpp)
target_link_libraries(make_fuzz_seeds fuzz_core)
target_compile_options(make_fuzz_seeds PRIVATE ${warnings})

if(MIRROR_MOCAP_MSG_INCLUDE_DIR AND EXISTS "${MIRROR_MOCAP_MSG_INCLUDE_DIR}/mirror_mocap/Blobs.h")
  # Debian's ROS headers live in /usr/include; only the serialisation and time libraries are needed.
  find_library(roscpp_serialization_lib roscpp_serialization REQUIRED)
  find_library(rostime_lib rostime REQUIRED)
  find_library(cpp_common_lib cpp_common REQUIRED)
  add_executable(fuzz_messages fuzz_messages.cpp "${repo}/src/ros/conversions.cpp")
  target_include_directories(fuzz_messages SYSTEM PRIVATE "${MIRROR_MOCAP_MSG_INCLUDE_DIR}")
  target_link_libraries(fuzz_messages fuzz_core ${roscpp_serialization_lib} ${rostime_lib} ${cpp_common_lib})
  target_compile_options(fuzz_messages PRIVATE -fsanitize=fuzzer ${warnings})
  target_link_options(fuzz_messages PRIVATE -fsanitize=fuzzer)
else()
  message(STATUS "MIRROR_MOCAP_MSG_INCLUDE_DIR not set: fuzz_messages is not built")
endif()

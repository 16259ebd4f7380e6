cmake_minimum_required(VERSION 3.16)
project(mirror_mocap CXX)

# MIRROR_MOCAP_CORE_ONLY builds the ROS-free core and simulator libraries with their unit tests
# and benchmarks, without catkin (quick iteration, sanitizer and fuzzer builds).
option(MIRROR_MOCAP_CORE_ONLY "Build only the ROS-free libraries, unit tests and benchmarks" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Warnings are always on; as errors only on request (CI: scripts/setup passes
# -DMIRROR_MOCAP_WERROR=ON when $MIRROR_MOCAP_WERROR says so), so that a newer compiler's new
# warning does not break a user's build.
option(MIRROR_MOCAP_WERROR "Treat compiler warnings as errors" OFF)
set(MIRROR_MOCAP_WARNINGS -Wall -Wextra -Wpedantic)
if(MIRROR_MOCAP_WERROR)
  list(APPEND MIRROR_MOCAP_WARNINGS -Werror)
endif()

# The checkout's real path: the catkin workspace reaches it through a symlink, and test data
# (../shared/data) lies beside the real checkout.
get_filename_component(MIRROR_MOCAP_REAL_SOURCE_DIR "${PROJECT_SOURCE_DIR}" REALPATH)
# A checkout elsewhere (a git worktree) names the folder with -DMIRROR_MOCAP_SHARED_DATA_DIR=...
if(NOT MIRROR_MOCAP_SHARED_DATA_DIR)
  get_filename_component(MIRROR_MOCAP_SHARED_DATA_DIR "${MIRROR_MOCAP_REAL_SOURCE_DIR}/../shared/data" ABSOLUTE)
endif()

find_package(Eigen3 REQUIRED)
# catkin_package(DEPENDS EIGEN3) exports EIGEN3_INCLUDE_DIRS, which not every Eigen3Config sets.
if(NOT EIGEN3_INCLUDE_DIRS)
  set(EIGEN3_INCLUDE_DIRS ${EIGEN3_INCLUDE_DIR})
endif()
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d videoio)
# The core needs no codecs: videoio (FFmpeg, GStreamer and the libraries they bring) is linked by
# the footage library alone, imgcodecs (GDAL, OpenEXR, ...) by it and the image codecs library; the
# core opens those two at run time when a run reads footage or encodes an image
# (core/run_time_library.h), so that the nodelets, the simulator, the benchmarks and `process` on a
# bag load without them. (videoio also brings libhwy, whose start-up code runs RDTSCP: valgrind
# announces that instruction but cannot run it on a CPU without it, so count_pipeline could not be
# counted there.)
set(MIRROR_MOCAP_CORE_OPENCV_LIBS opencv_core opencv_imgproc opencv_calib3d)
# Every file the package reads or writes is YAML through yaml-cpp (target yaml-cpp).
find_package(yaml-cpp REQUIRED)
# Face animation exports glTF 2.0 (core/gltf_export.h) through Debian's tinygltf.
find_package(TinyGLTF REQUIRED)
# Extraction's per-pixel pass in SIMD (Highway's headers; the pass picks the machine's instruction
# set itself, so libhwy, whose start-up code valgrind cannot run here, is not linked).
find_package(hwy REQUIRED)

# Sources are collected by folder, so that a new file needs no edit here.
file(GLOB MIRROR_MOCAP_CORE_SOURCES CONFIGURE_DEPENDS src/core/*.cpp)
file(GLOB MIRROR_MOCAP_OFFLINE_SOURCES CONFIGURE_DEPENDS src/offline/*.cpp)
file(GLOB MIRROR_MOCAP_SIM_SOURCES CONFIGURE_DEPENDS src/sim/*.cpp)
file(GLOB MIRROR_MOCAP_VIDEO_SOURCES CONFIGURE_DEPENDS src/video/*.cpp)
file(GLOB MIRROR_MOCAP_IMAGE_CODEC_SOURCES CONFIGURE_DEPENDS src/image_codecs/*.cpp)
file(GLOB MIRROR_MOCAP_UNIT_TEST_SOURCES CONFIGURE_DEPENDS test/unit/*.cpp)
file(GLOB MIRROR_MOCAP_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)

if(NOT MIRROR_MOCAP_CORE_ONLY)
  # The tools' command lines.
  find_package(Boost REQUIRED COMPONENTS program_options)
  # init_layout's scan files.
  find_package(tinyobjloader REQUIRED)
  find_package(assimp REQUIRED)
  find_package(catkin REQUIRED COMPONENTS
    roscpp nodelet pluginlib std_msgs sensor_msgs geometry_msgs visualization_msgs
    diagnostic_msgs diagnostic_updater dynamic_reconfigure tf2 tf2_ros tf2_msgs
    cv_bridge image_transport rosbag message_generation)

  add_message_files(FILES Blob2D.msg Blobs.msg Blendshapes.msg Candidate.msg Candidates.msg HeadPose.msg Marker.msg MarkerArray.msg Ray.msg)
  generate_messages(DEPENDENCIES std_msgs geometry_msgs)

  file(GLOB MIRROR_MOCAP_CFG_FILES RELATIVE "${PROJECT_SOURCE_DIR}" CONFIGURE_DEPENDS cfg/*.cfg)
  if(MIRROR_MOCAP_CFG_FILES)
    generate_dynamic_reconfigure_options(${MIRROR_MOCAP_CFG_FILES})
  endif()

  # This workspace's own devel space is no underlay of its install space: kept out of the library
  # search paths catkin writes into the installed mirror_mocapConfig.cmake (it is listed when the
  # build is configured with the devel space sourced).
  list(REMOVE_ITEM CATKIN_WORKSPACES ${CATKIN_DEVEL_PREFIX})
  catkin_package(
    INCLUDE_DIRS include
    LIBRARIES mirror_mocap_core mirror_mocap_offline mirror_mocap_sim mirror_mocap_video mirror_mocap_image_codecs mirror_mocap_ros
              mirror_mocap_nodelets
    CATKIN_DEPENDS roscpp nodelet std_msgs sensor_msgs geometry_msgs visualization_msgs
                   diagnostic_updater dynamic_reconfigure tf2 tf2_ros cv_bridge image_transport
                   rosbag message_runtime
    DEPENDS OpenCV EIGEN3)
  set(MIRROR_MOCAP_BUILD_SHARE_DIR ${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_SHARE_DESTINATION})
else()
  enable_testing()
  # The libraries in lib/ beside share/: the layout the run-time data lookup expects.
  set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
  set(MIRROR_MOCAP_BUILD_SHARE_DIR ${CMAKE_BINARY_DIR}/share/mirror_mocap)
endif()

# Source file names (__FILE__ in ROS_* log macros and assertions) are compiled relative to the
# package, so that no build path lands in an installed library or program. (The compiler sees the
# sources through PROJECT_SOURCE_DIR, the workspace's link, never through the checkout's real path,
# which is left out so that ccache hits across checkouts.)
set(MIRROR_MOCAP_PREFIX_MAPS ${PROJECT_SOURCE_DIR}=mirror_mocap ${CMAKE_BINARY_DIR}=build)
if(CATKIN_DEVEL_PREFIX)
  list(APPEND MIRROR_MOCAP_PREFIX_MAPS ${CATKIN_DEVEL_PREFIX}=devel)
endif()
list(REMOVE_DUPLICATES MIRROR_MOCAP_PREFIX_MAPS)
foreach(prefix_map ${MIRROR_MOCAP_PREFIX_MAPS})
  add_compile_options(-ffile-prefix-map=${prefix_map})
endforeach()

# The package's files are found at run time in <lib>/../share/mirror_mocap, beside the libraries
# (sim::dataDirectory, packageDirectory): no build path is compiled into a library or program, so
# that the installed package uses its own share folder. In the build tree that folder links to
# the source's config/ and data/, the folders the code reads. Not launch/ or rviz/: roslaunch looks
# for "mirror_mocap track.launch" in the devel share folder and in the source, and refuses a name
# it finds twice (links made by an earlier build are removed).
set(MIRROR_MOCAP_SHARE_ITEMS config data)
file(MAKE_DIRECTORY ${MIRROR_MOCAP_BUILD_SHARE_DIR})
foreach(item ${MIRROR_MOCAP_SHARE_ITEMS})
  file(CREATE_LINK ${MIRROR_MOCAP_REAL_SOURCE_DIR}/${item} ${MIRROR_MOCAP_BUILD_SHARE_DIR}/${item} SYMBOLIC)
endforeach()
foreach(item launch rviz nodelet_plugins.xml)
  if(IS_SYMLINK ${MIRROR_MOCAP_BUILD_SHARE_DIR}/${item})
    file(REMOVE ${MIRROR_MOCAP_BUILD_SHARE_DIR}/${item})
  endif()
endforeach()

# ---- Layer 1: ROS-free core (Eigen, OpenCV, std) and simulator -------------------------------
# The core is the run-time library: what the nodelets and the offline pipeline run (src/core).
add_library(mirror_mocap_core SHARED ${MIRROR_MOCAP_CORE_SOURCES})
target_include_directories(mirror_mocap_core PUBLIC include)
target_include_directories(mirror_mocap_core SYSTEM PUBLIC ${EIGEN3_INCLUDE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(mirror_mocap_core PUBLIC ${MIRROR_MOCAP_CORE_OPENCV_LIBS} yaml-cpp PRIVATE TinyGLTF::TinyGLTF ${CMAKE_DL_LIBS})
# Highway's foreach_target includes the SIMD file again by its path from the package's root.
target_include_directories(mirror_mocap_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(mirror_mocap_core PRIVATE ${MIRROR_MOCAP_WARNINGS})
set_target_properties(mirror_mocap_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The offline library (src/offline; headers in include/mirror_mocap/core): C3D files, the
# evaluation against ground truth with its PNG plots, mirror calibration. For the tools and the
# tests; no nodelet loads it.
add_library(mirror_mocap_offline SHARED ${MIRROR_MOCAP_OFFLINE_SOURCES})
target_link_libraries(mirror_mocap_offline PUBLIC mirror_mocap_core)
target_compile_options(mirror_mocap_offline PRIVATE ${MIRROR_MOCAP_WARNINGS})
set_target_properties(mirror_mocap_offline PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(mirror_mocap_sim SHARED ${MIRROR_MOCAP_SIM_SOURCES})
target_link_libraries(mirror_mocap_sim PUBLIC mirror_mocap_core)
target_compile_options(mirror_mocap_sim PRIVATE ${MIRROR_MOCAP_WARNINGS})
set_target_properties(mirror_mocap_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Recorded footage (video files, image sequences): core::openFrameSource opens this library at run
# time, and a program may link it for its sources.
add_library(mirror_mocap_video SHARED ${MIRROR_MOCAP_VIDEO_SOURCES})
# Video files are decoded through FFmpeg's libraries themselves (src/video/frame_source.cpp), whose
# decoder threads can be set; videoio stays for the programs and tests that write videos.
find_package(PkgConfig REQUIRED)
pkg_check_modules(MIRROR_MOCAP_FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale)
target_link_libraries(mirror_mocap_video PUBLIC mirror_mocap_core opencv_videoio opencv_imgcodecs
                      PRIVATE PkgConfig::MIRROR_MOCAP_FFMPEG)
target_include_directories(mirror_mocap_video PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(mirror_mocap_video PRIVATE ${MIRROR_MOCAP_WARNINGS})
set_target_properties(mirror_mocap_video PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Image file codecs in memory (core::encodeImage / decodeImage open this library at run time).
add_library(mirror_mocap_image_codecs SHARED ${MIRROR_MOCAP_IMAGE_CODEC_SOURCES})
target_link_libraries(mirror_mocap_image_codecs PRIVATE opencv_core opencv_imgcodecs)
target_include_directories(mirror_mocap_image_codecs PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} SYSTEM ${OpenCV_INCLUDE_DIRS})
target_compile_options(mirror_mocap_image_codecs PRIVATE ${MIRROR_MOCAP_WARNINGS})
# Opened, not linked: every program built with the core builds them too.
add_dependencies(mirror_mocap_core mirror_mocap_image_codecs)

# Real third-party data the tests and benchmarks need is in the checkout (test/data); only the
# large rendered clip is read from the shared data folder, and its tests skip without it.
set(MIRROR_MOCAP_TEST_DEFINITIONS
  MIRROR_MOCAP_SOURCE_DIR="${MIRROR_MOCAP_REAL_SOURCE_DIR}"
  MIRROR_MOCAP_TEST_DATA_DIR="${MIRROR_MOCAP_REAL_SOURCE_DIR}/test/data"
  MIRROR_MOCAP_SHARED_DATA_DIR="${MIRROR_MOCAP_SHARED_DATA_DIR}")

# ---- Benchmarks: one program per file in bench/ ------------------------------------------------
# Built for the developers (they read config/ from the source tree and measure the build at hand;
# scripts/count_instructions runs them from the devel space), not installed: Google Benchmark is
# an optional build-time find, so an installed package would differ with the build machine.
find_package(benchmark QUIET)
if(benchmark_FOUND)
  foreach(bench_src ${MIRROR_MOCAP_BENCH_SOURCES})
    get_filename_component(bench_name ${bench_src} NAME_WE)
    add_executable(mirror_mocap_${bench_name} ${bench_src})
    set_target_properties(mirror_mocap_${bench_name} PROPERTIES OUTPUT_NAME ${bench_name})
    # imgcodecs: the rendered clip's frames (test/unit/rendered_truth.h)
    target_link_libraries(mirror_mocap_${bench_name} mirror_mocap_sim opencv_imgcodecs benchmark::benchmark)
    if(bench_name STREQUAL "rendered_jaw_open")
      target_link_libraries(mirror_mocap_${bench_name} mirror_mocap_offline)  # its plot
    endif()
    if(bench_name STREQUAL "evaluate_init")
      # its command line, read as the tools read theirs (src/tools/command_line.h)
      find_package(Boost REQUIRED COMPONENTS program_options)
      target_link_libraries(mirror_mocap_${bench_name} Boost::program_options)
    endif()
    target_compile_options(mirror_mocap_${bench_name} PRIVATE ${MIRROR_MOCAP_WARNINGS})
    target_compile_definitions(mirror_mocap_${bench_name} PRIVATE ${MIRROR_MOCAP_TEST_DEFINITIONS})
  endforeach()
endif()

if(MIRROR_MOCAP_CORE_ONLY)
  find_package(GTest REQUIRED)
  add_executable(mirror_mocap_unit_tests ${MIRROR_MOCAP_UNIT_TEST_SOURCES})
  target_link_libraries(mirror_mocap_unit_tests mirror_mocap_sim mirror_mocap_video mirror_mocap_offline TinyGLTF::TinyGLTF
                        GTest::gtest GTest::gtest_main)
  target_compile_options(mirror_mocap_unit_tests PRIVATE ${MIRROR_MOCAP_WARNINGS})
  target_compile_definitions(mirror_mocap_unit_tests PRIVATE ${MIRROR_MOCAP_TEST_DEFINITIONS})
  add_test(NAME mirror_mocap_unit_tests COMMAND mirror_mocap_unit_tests)
  return()
endif()

# ---- Layer 2: message conversions and parameter loading --------------------------------------
include_directories(SYSTEM ${catkin_INCLUDE_DIRS})
file(GLOB MIRROR_MOCAP_ROS_SOURCES CONFIGURE_DEPENDS src/ros/*.cpp)
add_library(mirror_mocap_ros SHARED ${MIRROR_MOCAP_ROS_SOURCES})
target_link_libraries(mirror_mocap_ros PUBLIC mirror_mocap_sim ${catkin_LIBRARIES} PRIVATE ${CMAKE_DL_LIBS})
target_compile_options(mirror_mocap_ros PRIVATE ${MIRROR_MOCAP_WARNINGS})
add_dependencies(mirror_mocap_ros ${PROJECT_NAME}_generate_messages_cpp)
if(MIRROR_MOCAP_CFG_FILES)
  add_dependencies(mirror_mocap_ros ${PROJECT_NAME}_gencfg)
endif()

# ---- Layer 3: nodelets (one file each) and their standalone nodes -----------------------------
file(GLOB MIRROR_MOCAP_NODELET_SOURCES CONFIGURE_DEPENDS src/nodelets/*.cpp)
set(MIRROR_MOCAP_LIBRARIES mirror_mocap_core mirror_mocap_offline mirror_mocap_sim mirror_mocap_video mirror_mocap_image_codecs
    mirror_mocap_ros)
if(MIRROR_MOCAP_NODELET_SOURCES)
  add_library(mirror_mocap_nodelets SHARED ${MIRROR_MOCAP_NODELET_SOURCES})
  target_link_libraries(mirror_mocap_nodelets mirror_mocap_ros ${catkin_LIBRARIES})
  target_compile_options(mirror_mocap_nodelets PRIVATE ${MIRROR_MOCAP_WARNINGS})
  list(APPEND MIRROR_MOCAP_LIBRARIES mirror_mocap_nodelets)
endif()

file(GLOB MIRROR_MOCAP_NODE_SOURCES CONFIGURE_DEPENDS src/nodes/*.cpp)
foreach(node_src ${MIRROR_MOCAP_NODE_SOURCES})
  get_filename_component(node_name ${node_src} NAME_WE)
  add_executable(mirror_mocap_${node_name} ${node_src})
  set_target_properties(mirror_mocap_${node_name} PROPERTIES OUTPUT_NAME ${node_name})
  target_link_libraries(mirror_mocap_${node_name} ${catkin_LIBRARIES})
  target_compile_options(mirror_mocap_${node_name} PRIVATE ${MIRROR_MOCAP_WARNINGS})
  list(APPEND MIRROR_MOCAP_EXECUTABLES mirror_mocap_${node_name})
endforeach()

# ---- Layer 4: tools (one program per file in src/tools/) --------------------------------------
# The tools read their command lines with Boost.Program_options (src/tools/command_line.h).
find_package(Boost REQUIRED COMPONENTS program_options)
file(GLOB MIRROR_MOCAP_TOOL_SOURCES CONFIGURE_DEPENDS src/tools/*.cpp)
set(MIRROR_MOCAP_FOOTAGE_TOOLS process play_frames init_layout)  # the tools that read recorded footage
set(MIRROR_MOCAP_IMAGE_FILE_TOOLS calibrate_mirrors train_colours)  # imread
set(MIRROR_MOCAP_OFFLINE_TOOLS process evaluate calibrate_mirrors)  # C3D, evaluation, mirror calibration
foreach(tool_src ${MIRROR_MOCAP_TOOL_SOURCES})
  get_filename_component(tool_name ${tool_src} NAME_WE)
  add_executable(mirror_mocap_${tool_name} ${tool_src})
  set_target_properties(mirror_mocap_${tool_name} PROPERTIES OUTPUT_NAME ${tool_name})
  target_link_libraries(mirror_mocap_${tool_name} mirror_mocap_ros ${catkin_LIBRARIES} Boost::program_options)
  if(tool_name IN_LIST MIRROR_MOCAP_FOOTAGE_TOOLS)
    add_dependencies(mirror_mocap_${tool_name} mirror_mocap_video)  # opened for footage (core::openFrameSource)
  endif()
  if(tool_name IN_LIST MIRROR_MOCAP_IMAGE_FILE_TOOLS)
    target_link_libraries(mirror_mocap_${tool_name} opencv_imgcodecs)
  endif()
  if(tool_name IN_LIST MIRROR_MOCAP_OFFLINE_TOOLS)
    target_link_libraries(mirror_mocap_${tool_name} mirror_mocap_offline)
  endif()
  if(tool_name STREQUAL "init_layout")
    # --pick (highgui); --scan: OBJ (tinyobjloader, the file's vertex order) and PLY (Assimp).
    target_link_libraries(mirror_mocap_${tool_name} opencv_highgui tinyobjloader::tinyobjloader assimp::assimp)
  endif()
  if(tool_name STREQUAL "convert_config")
    target_link_libraries(mirror_mocap_${tool_name} Boost::program_options)
  endif()
  target_compile_options(mirror_mocap_${tool_name} PRIVATE ${MIRROR_MOCAP_WARNINGS})
  list(APPEND MIRROR_MOCAP_EXECUTABLES mirror_mocap_${tool_name})
endforeach()

install(TARGETS ${MIRROR_MOCAP_LIBRARIES}
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
if(MIRROR_MOCAP_EXECUTABLES)
  install(TARGETS ${MIRROR_MOCAP_EXECUTABLES} RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()
install(DIRECTORY include/${PROJECT_NAME}/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY launch config rviz data DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(FILES nodelet_plugins.xml LICENSE CHANGELOG.rst DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
# The generated Python modules are installed from the devel space together with the byte code
# compiled there, which names the devel space's files; Python compiles them again where installed.
install(CODE "
  file(GLOB_RECURSE mirror_mocap_devel_byte_code
       \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_PYTHON_DESTINATION}/*.pyc\")
  if(mirror_mocap_devel_byte_code)
    file(REMOVE \${mirror_mocap_devel_byte_code})
  endif()")

# ---- Tests -----------------------------------------------------------------------------------
if(CATKIN_ENABLE_TESTING)
  # Unit tests of the ROS-free layers: one gtest binary, no ROS master.
  catkin_add_gtest(mirror_mocap_unit_tests ${MIRROR_MOCAP_UNIT_TEST_SOURCES})
  # tinygltf: the glTF read-back
  target_link_libraries(mirror_mocap_unit_tests mirror_mocap_sim mirror_mocap_video mirror_mocap_offline TinyGLTF::TinyGLTF
                        gtest_main)
  target_compile_options(mirror_mocap_unit_tests PRIVATE ${MIRROR_MOCAP_WARNINGS})
  target_compile_definitions(mirror_mocap_unit_tests PRIVATE ${MIRROR_MOCAP_TEST_DEFINITIONS})

  # Tests of the ROS layers that need no master (conversions, nodelet logic with fake messages).
  file(GLOB MIRROR_MOCAP_ROS_UNIT_TEST_SOURCES CONFIGURE_DEPENDS test/ros_unit/*.cpp)
  if(MIRROR_MOCAP_ROS_UNIT_TEST_SOURCES)
    catkin_add_gtest(mirror_mocap_ros_unit_tests ${MIRROR_MOCAP_ROS_UNIT_TEST_SOURCES})
    # Boost.Program_options: the tests compile the process and evaluate tools' sources.
    target_link_libraries(mirror_mocap_ros_unit_tests mirror_mocap_ros mirror_mocap_video mirror_mocap_offline ${catkin_LIBRARIES}
                          Boost::program_options gtest_main)
    add_dependencies(mirror_mocap_ros_unit_tests ${MIRROR_MOCAP_EXECUTABLES})  # some tests run the tools
    target_compile_options(mirror_mocap_ros_unit_tests PRIVATE ${MIRROR_MOCAP_WARNINGS})
    target_compile_definitions(mirror_mocap_ros_unit_tests PRIVATE ${MIRROR_MOCAP_TEST_DEFINITIONS})
  endif()

  # The installed package on its own: test/install/install_test.py installs the workspace's build
  # into a temporary folder (DESTDIR=... cmake --install) and runs simulate -> process -> evaluate and track.launch
  # from there with the source and build trees hidden, and looks for their paths in every
  # installed file.
  set(MIRROR_MOCAP_BUILD_PATHS ${MIRROR_MOCAP_REAL_SOURCE_DIR} ${PROJECT_SOURCE_DIR} ${CMAKE_SOURCE_DIR}
      ${CMAKE_BINARY_DIR} ${CATKIN_DEVEL_PREFIX})
  list(REMOVE_DUPLICATES MIRROR_MOCAP_BUILD_PATHS)
  string(REPLACE ";" " " MIRROR_MOCAP_BUILD_PATH_ARGS "${MIRROR_MOCAP_BUILD_PATHS}")
  # One shell command line: catkin's run_tests.py runs each COMMAND item through the shell.
  catkin_run_tests_target(install simulated_demo install-simulated_demo.xml
    COMMAND "${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/test/install/install_test.py --build-dir ${CMAKE_BINARY_DIR} --install-prefix ${CMAKE_INSTALL_PREFIX} --devel-prefix ${CATKIN_DEVEL_PREFIX} --forbid ${MIRROR_MOCAP_BUILD_PATH_ARGS} --hide ${MIRROR_MOCAP_BUILD_PATH_ARGS} --results ${CATKIN_TEST_RESULTS_DIR}/${PROJECT_NAME}/install-simulated_demo.xml"
    DEPENDENCIES ${MIRROR_MOCAP_LIBRARIES} ${MIRROR_MOCAP_EXECUTABLES})

  # ROS-level tests: test/ros/NAME.test with an optional gtest node test/ros/NAME.cpp.
  find_package(rostest REQUIRED)
  # A simulated clip for the bag-playback rostest of track.launch, made when the tests are built.
  set(MIRROR_MOCAP_TEST_CLIP ${CMAKE_CURRENT_BINARY_DIR}/test_clip.bag)
  add_custom_command(OUTPUT ${MIRROR_MOCAP_TEST_CLIP}
    COMMAND mirror_mocap_simulate --out ${MIRROR_MOCAP_TEST_CLIP} --frames 300 --seed 1
            --layout-out ${CMAKE_CURRENT_BINARY_DIR}/test_clip.layout.yaml
    DEPENDS mirror_mocap_simulate)
  # Another face with the paper's neutral start and head markers of a colour class of their own
  # (named by the colours file's head_colour), for track.launch without a layout.
  set(MIRROR_MOCAP_INIT_CLIP ${CMAKE_CURRENT_BINARY_DIR}/init_clip.bag)
  file(READ ${PROJECT_SOURCE_DIR}/config/colours.yaml MIRROR_MOCAP_COLOURS)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/init_clip.colours.yaml "head_colour: 3\n${MIRROR_MOCAP_COLOURS}")
  add_custom_command(OUTPUT ${MIRROR_MOCAP_INIT_CLIP}
    COMMAND mirror_mocap_simulate --out ${MIRROR_MOCAP_INIT_CLIP} --frames 360 --seed 3 --neutral-start 3 --head-colour 3
            --layout-out ${CMAKE_CURRENT_BINARY_DIR}/init_clip.truth.layout.yaml
    DEPENDS mirror_mocap_simulate)
  add_custom_target(mirror_mocap_test_clip DEPENDS ${MIRROR_MOCAP_TEST_CLIP} ${MIRROR_MOCAP_INIT_CLIP})
  add_dependencies(tests mirror_mocap_test_clip)
  # The face meshes of the target:= rostest: the ICT neutral and another person's ICT face.
  set(MIRROR_MOCAP_TEST_FACE ${CMAKE_CURRENT_BINARY_DIR}/test_face_ict.obj)
  set(MIRROR_MOCAP_TEST_TARGET ${CMAKE_CURRENT_BINARY_DIR}/test_face_ict_identity7.obj)
  add_custom_command(OUTPUT ${MIRROR_MOCAP_TEST_FACE} ${MIRROR_MOCAP_TEST_TARGET}
    COMMAND mirror_mocap_simulate --face ict --frames 1 --quiet --out ${CMAKE_CURRENT_BINARY_DIR}/test_face_ict.bag
            --face-out ${MIRROR_MOCAP_TEST_FACE}
    COMMAND mirror_mocap_simulate --face ict --identity 7 --frames 1 --quiet
            --out ${CMAKE_CURRENT_BINARY_DIR}/test_face_ict_identity7.bag --face-out ${MIRROR_MOCAP_TEST_TARGET}
    DEPENDS mirror_mocap_simulate)
  add_custom_target(mirror_mocap_test_faces DEPENDS ${MIRROR_MOCAP_TEST_FACE} ${MIRROR_MOCAP_TEST_TARGET})
  add_dependencies(tests mirror_mocap_test_faces)
  file(GLOB MIRROR_MOCAP_ROSTESTS CONFIGURE_DEPENDS test/ros/*.test)
  foreach(rostest_file ${MIRROR_MOCAP_ROSTESTS})
    get_filename_component(test_name ${rostest_file} NAME_WE)
    if(test_name STREQUAL "track_launch_bag")
      add_rostest(test/ros/${test_name}.test ARGS bag:=${MIRROR_MOCAP_TEST_CLIP}
                  layout:=${CMAKE_CURRENT_BINARY_DIR}/test_clip.layout.yaml DEPENDENCIES mirror_mocap_test_clip)
    elseif(test_name STREQUAL "track_launch_init_automatic")
      # The clip of track_launch_init with head markers found automatically: that test's program.
      add_rostest(test/ros/${test_name}.test ARGS clip:=${CMAKE_CURRENT_BINARY_DIR}/init_clip
                  DEPENDENCIES mirror_mocap_track_launch_init mirror_mocap_test_clip)
    elseif(EXISTS "${PROJECT_SOURCE_DIR}/test/ros/${test_name}.cpp")
      # add_rostest_gtest without its limits: launch arguments for the tests that need them.
      set(rostest_args "")
      set(rostest_deps "")
      if(test_name STREQUAL "track_launch_init")
        set(rostest_deps mirror_mocap_test_clip)
        # One argument (the target's name holds it): the clip's stem, beside which its files lie.
        set(rostest_args ARGS clip:=${CMAKE_CURRENT_BINARY_DIR}/init_clip)
      elseif(test_name STREQUAL "track_launch_video")
        # The clip lies beside the checkout, not in it: without it the launch starts no graph and
        # the test skips (CMake looks once; re-run it after adding the clip).
        set(clip_dir ${MIRROR_MOCAP_SHARED_DATA_DIR}/rendered/blender_jaw)
        set(clip_present false)
        if(EXISTS "${clip_dir}/truth.json")
          set(clip_present true)
        endif()
        set(rostest_args ARGS clip:=${clip_dir} clip_present:=${clip_present})
      elseif(test_name STREQUAL "track_launch_target")
        # One folder argument: the test's target name holds its arguments, and four paths make it too long.
        set(rostest_args ARGS made:=${CMAKE_CURRENT_BINARY_DIR})
        set(rostest_deps mirror_mocap_test_clip mirror_mocap_test_faces)
      endif()
      add_executable(mirror_mocap_${test_name} EXCLUDE_FROM_ALL test/ros/${test_name}.cpp)
      target_include_directories(mirror_mocap_${test_name} SYSTEM PRIVATE ${GTEST_INCLUDE_DIRS})
      # The offline library: marker_comparison.h evaluates with core::evaluation.
      target_link_libraries(mirror_mocap_${test_name} mirror_mocap_ros mirror_mocap_offline ${catkin_LIBRARIES}
                            ${GTEST_LIBRARIES})
      target_compile_options(mirror_mocap_${test_name} PRIVATE ${MIRROR_MOCAP_WARNINGS})
      target_compile_definitions(mirror_mocap_${test_name} PRIVATE ${MIRROR_MOCAP_TEST_DEFINITIONS})
      add_dependencies(tests mirror_mocap_${test_name})
      add_rostest(test/ros/${test_name}.test ${rostest_args} DEPENDENCIES mirror_mocap_${test_name} ${rostest_deps})
    else()
      add_rostest(test/ros/${test_name}.test)
    endif()
  endforeach()
endif()

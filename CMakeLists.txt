cmake_minimum_required(VERSION 3.25)
project(galopp LANGUAGES CXX VERSION 0.1.0)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(GALOPP_CUDA AUTO CACHE STRING "Build the CUDA backend: AUTO (when nvcc is found), ON, OFF")
set_property(CACHE GALOPP_CUDA PROPERTY STRINGS AUTO ON OFF)
set(GALOPP_SANITIZE "" CACHE STRING "Sanitizers for a checking build, e.g. address,undefined")
option(GALOPP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GALOPP_BUILD_PYTHON "Build the pybind11 extension" ON)

if(GALOPP_SANITIZE)
  add_compile_options(-fsanitize=${GALOPP_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${GALOPP_SANITIZE})
endif()

# ---- CUDA -------------------------------------------------------------------------------
set(GALOPP_WITH_CUDA OFF)
if(NOT GALOPP_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      set(CMAKE_CUDA_ARCHITECTURES 90)
    endif()
    enable_language(CUDA)
    set(CMAKE_CUDA_STANDARD 17)
    set(GALOPP_WITH_CUDA ON)
  elseif(GALOPP_CUDA STREQUAL "ON")
    message(FATAL_ERROR "GALOPP_CUDA=ON but no CUDA compiler (nvcc) was found")
  endif()
endif()
message(STATUS "galopp: CUDA backend ${GALOPP_WITH_CUDA}")

# ---- dependencies -------------------------------------------------------------------------
if(NOT DEFINED ENV{TORCH_CUDA_ARCH_LIST})
  set(ENV{TORCH_CUDA_ARCH_LIST} "9.0")
endif()
if(NOT Torch_DIR)
  execute_process(COMMAND python3 -c "import torch;print(torch.utils.cmake_prefix_path)"
                  OUTPUT_VARIABLE GALOPP_TORCH_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
  list(APPEND CMAKE_PREFIX_PATH "${GALOPP_TORCH_PREFIX}")
endif()
find_package(Torch REQUIRED)
find_package(yaml-cpp REQUIRED)
if(TARGET yaml-cpp::yaml-cpp)
  set(GALOPP_YAML yaml-cpp::yaml-cpp)
else()
  set(GALOPP_YAML yaml-cpp)  # Debian 12's yaml-cpp 0.7 exports the plain name
endif()
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG QUIET)
find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs videoio)
if(OpenCV_FOUND)
  message(STATUS "galopp: OpenCV ${OpenCV_VERSION} (PNG maps, INTER_AREA oracle, renders)")
else()
  message(STATUS "galopp: OpenCV not found (PNG maps, oracle tests and video renders off)")
endif()

# ---- libraries ----------------------------------------------------------------------------
# kernels: the SPEC's rules as header-only host-device functions.
add_library(galopp_kernels INTERFACE)
target_include_directories(galopp_kernels INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})

find_package(Threads REQUIRED)

# common: what every layer uses: errors, checked file writes, the progress line, the thread
# pool, config-key tables (over yaml-cpp). No torch.
add_library(galopp_common STATIC common/config_keys.cpp common/files.cpp common/lock.cpp common/progress.cpp
                                 common/thread_pool.cpp)
target_include_directories(galopp_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(galopp_common PUBLIC ${GALOPP_YAML} Threads::Threads)

# core: config, maps, CPU backend. No torch here (fast to build, fuzzable).
add_library(galopp_core STATIC vecenv/config.cpp vecenv/maps.cpp vecenv/floor_plan.cpp vecenv/cpu_backend.cpp)
target_link_libraries(galopp_core PUBLIC galopp_common galopp_kernels ${GALOPP_YAML})
target_compile_definitions(galopp_core PRIVATE GALOPP_SOURCE_MAPS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/maps")
if(OpenCV_FOUND)
  target_compile_definitions(galopp_core PUBLIC GALOPP_HAVE_OPENCV)
  target_link_libraries(galopp_core PUBLIC ${OpenCV_LIBS})
  target_include_directories(galopp_core PUBLIC ${OpenCV_INCLUDE_DIRS})
endif()

# vecenv: the batched environment over torch tensors, evaluation, the reference planner.
add_library(galopp_vecenv STATIC vecenv/vec_env.cpp vecenv/evaluate.cpp vecenv/planner.cpp vecenv/render.cpp)
target_link_libraries(galopp_vecenv PUBLIC galopp_core ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
# LibTorch ships its own {fmt} headers (v12) ahead of the system's on the include path; use
# them header-only so that no other {fmt} library is linked beside torch. Text is formatted
# with fmt from here up; the torch-free libraries galopp_common, galopp_core and
# galopp_hw_link have no fmt.
target_compile_definitions(galopp_vecenv PUBLIC FMT_HEADER_ONLY)

if(GALOPP_WITH_CUDA)
  add_library(galopp_cuda STATIC kernels/cuda/backend.cu)
  target_link_libraries(galopp_cuda PUBLIC galopp_kernels)
  target_compile_options(galopp_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -lineinfo>)
  set_target_properties(galopp_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
  # The Backend over the kernels' entry points (kernels/cuda/launch.h) is vecenv's: the
  # kernels know nothing of the layer above.
  target_sources(galopp_vecenv PRIVATE vecenv/cuda_stream.cpp vecenv/cuda_backend.cpp)
  target_compile_definitions(galopp_vecenv PUBLIC GALOPP_WITH_CUDA)
  target_link_libraries(galopp_vecenv PUBLIC galopp_cuda)
endif()

# train: networks, MAPPO, checkpoints. mappo.cpp is the algorithm, runner.cpp the run loop
# around it; the machinery they call is in the files beside them.
add_library(galopp_train STATIC train/train_config.cpp train/networks.cpp train/mappo.cpp train/value_norm.cpp
                                train/runner.cpp train/cuda_graphs.cpp train/optimizers.cpp train/device.cpp
                                train/profiling.cpp train/checkpoint.cpp train/archive_io.cpp train/run_log.cpp train/learned_policy.cpp
                                train/eval_marks.cpp train/distributed.cpp train/tensorboard_follower.cpp
                               train/multi_run.cpp)
target_link_libraries(galopp_train PUBLIC galopp_vecenv)
# CPU ranks started by `--nproc-per-node` run `python3 -m galopp.distributed` from this build.
set_source_files_properties(train/distributed.cpp PROPERTIES COMPILE_DEFINITIONS
                            GALOPP_PYTHON_DIR="${CMAKE_CURRENT_BINARY_DIR}/python")
# NCCL process groups for CUDA ranks (docs/DISTRIBUTED.md): torch's ProcessGroupNCCL, built
# against the headers of the torch wheel and the nccl.h of the nvidia-nccl wheel it depends on.
if(GALOPP_WITH_CUDA)
  execute_process(COMMAND python3 -c "import nvidia.nccl as n; print(list(n.__path__)[0])"
                  OUTPUT_VARIABLE GALOPP_NCCL_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  find_path(GALOPP_NCCL_INCLUDE nccl.h PATHS "${GALOPP_NCCL_ROOT}/include" NO_DEFAULT_PATH)
  find_library(GALOPP_NCCL_LIB NAMES nccl libnccl.so.2 PATHS "${GALOPP_NCCL_ROOT}/lib" NO_DEFAULT_PATH)
  if(GALOPP_NCCL_INCLUDE AND GALOPP_NCCL_LIB)
    target_sources(galopp_train PRIVATE train/distributed_nccl.cpp)
    set_source_files_properties(train/distributed_nccl.cpp PROPERTIES COMPILE_DEFINITIONS "USE_C10D_NCCL;USE_CUDA")
    target_include_directories(galopp_train PRIVATE ${GALOPP_NCCL_INCLUDE})
    target_compile_definitions(galopp_train PRIVATE GALOPP_WITH_NCCL)
    target_link_libraries(galopp_train PUBLIC ${GALOPP_NCCL_LIB})
    message(STATUS "galopp: NCCL process groups on (${GALOPP_NCCL_INCLUDE})")
  else()
    message(STATUS "galopp: NCCL process groups off (nccl.h of the nvidia-nccl wheel not found)")
  endif()
endif()

# hw: the Crazyflie side (issue 18), on top of vecenv/train. galopp_hw_link has no torch
# (CRTP codec, arena geometry, transports, the Crazyflie client): galopp-cfsim needs only it.
# The Crazyradio transport is built only when libusb-1.0 is found; nothing requires it.
find_package(Eigen3 3.3 QUIET NO_MODULE)
option(GALOPP_LIBUSB "Build the Crazyradio transport when libusb-1.0 is found" ON)
if(TARGET Eigen3::Eigen)
  find_package(PkgConfig QUIET)
  if(GALOPP_LIBUSB AND PkgConfig_FOUND)
    pkg_check_modules(LIBUSB QUIET IMPORTED_TARGET libusb-1.0)
  endif()
  add_library(galopp_hw_link STATIC hw/crtp.cpp hw/arena.cpp hw/transport.cpp hw/crazyflie.cpp)
  target_include_directories(galopp_hw_link PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(galopp_hw_link PUBLIC galopp_common Eigen3::Eigen)
  if(LIBUSB_FOUND)
    target_compile_definitions(galopp_hw_link PRIVATE GALOPP_HAVE_LIBUSB)
    target_link_libraries(galopp_hw_link PRIVATE PkgConfig::LIBUSB)
    message(STATUS "galopp: Crazyradio transport on (libusb-1.0 ${LIBUSB_VERSION})")
  else()
    message(STATUS "galopp: Crazyradio transport off (libusb-1.0 not found)")
  endif()
  add_library(galopp_hw STATIC hw/executor.cpp)
  target_link_libraries(galopp_hw PUBLIC galopp_hw_link galopp_train)
  # hw/sim: simulated Crazyflies over UDP CRTP (galopp-cfsim, the executor's tests).
  add_library(galopp_hw_sim STATIC hw/sim/sim_crazyflie.cpp)
  target_link_libraries(galopp_hw_sim PUBLIC galopp_hw_link)
else()
  message(STATUS "galopp: hw/ off (Eigen3 not found)")
endif()

# ---- apps ---------------------------------------------------------------------------------
# galopp_cli: the command line as a library, for the binary and the Python module.
add_library(galopp_cli STATIC apps/galopp.cpp apps/commands.cpp apps/bench.cpp apps/soak.cpp)
set_target_properties(galopp_cli PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(galopp_cli PUBLIC galopp_train)
if(CLI11_FOUND)
  target_link_libraries(galopp_cli PRIVATE CLI11::CLI11)
endif()
target_compile_definitions(galopp_cli PRIVATE GALOPP_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
add_executable(galopp apps/main.cpp)
target_link_libraries(galopp PRIVATE galopp_cli)

# galopp-maps: a map pool as ASCII map files and a summary (no torch).
add_executable(galopp-maps apps/galopp_maps.cpp)
target_link_libraries(galopp-maps PRIVATE galopp_core)
if(CLI11_FOUND)
  target_link_libraries(galopp-maps PRIVATE CLI11::CLI11)
endif()

if(TARGET galopp_hw)
  # galopp-cfsim: simulated Crazyflies over UDP CRTP; galopp-fly: the executor.
  add_executable(galopp-cfsim apps/galopp_cfsim.cpp)
  target_link_libraries(galopp-cfsim PRIVATE galopp_hw_sim)
  add_executable(galopp-fly apps/galopp_fly.cpp)
  target_link_libraries(galopp-fly PRIVATE galopp_hw)
  if(CLI11_FOUND)
    target_link_libraries(galopp-cfsim PRIVATE CLI11::CLI11)
    target_link_libraries(galopp-fly PRIVATE CLI11::CLI11)
  endif()
endif()

# ---- Python ------------------------------------------------------------------------------
# galopp._galopp against the same LibTorch, with torch's own pybind11 and libtorch_python.
# The package (python/galopp/*.py + the extension) is assembled in ${build}/python/galopp.
if(GALOPP_BUILD_PYTHON)
  find_package(Python3 COMPONENTS Interpreter Development.Module)
  find_library(GALOPP_TORCH_PYTHON torch_python PATHS "${TORCH_INSTALL_PREFIX}/lib" NO_DEFAULT_PATH)
  if(Python3_FOUND AND GALOPP_TORCH_PYTHON)
    Python3_add_library(_galopp MODULE WITH_SOABI bindings/galopp_py.cpp)
    target_link_libraries(_galopp PRIVATE galopp_train galopp_cli ${GALOPP_TORCH_PYTHON})
    set(GALOPP_PY_DIR ${CMAKE_CURRENT_BINARY_DIR}/python/galopp)
    set_target_properties(_galopp PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${GALOPP_PY_DIR})
    file(GLOB GALOPP_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/galopp/*.py)
    add_custom_target(galopp_py_package ALL
      COMMAND ${CMAKE_COMMAND} -E make_directory ${GALOPP_PY_DIR}
      COMMAND ${CMAKE_COMMAND} -E copy_if_different ${GALOPP_PY_SOURCES} ${GALOPP_PY_DIR}
      DEPENDS ${GALOPP_PY_SOURCES})
    add_dependencies(_galopp galopp_py_package)
    if(SKBUILD)
      install(TARGETS _galopp LIBRARY DESTINATION galopp)
      install(FILES ${GALOPP_PY_SOURCES} DESTINATION galopp)
      install(DIRECTORY maps/ DESTINATION galopp/maps)
    endif()
    message(STATUS "galopp: Python module for ${Python3_EXECUTABLE}")
  else()
    message(STATUS "galopp: Python module off (Python3 development files or libtorch_python not found)")
  endif()
endif()

# ---- tests --------------------------------------------------------------------------------
if(GALOPP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

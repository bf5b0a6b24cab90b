find_package(GTest REQUIRED)
include(GoogleTest)

# Rules and core: no torch, quick to build.
add_executable(test_core test_rules.cpp test_config_maps.cpp)
target_link_libraries(test_core PRIVATE galopp_core GTest::gtest_main)
gtest_discover_tests(test_core DISCOVERY_TIMEOUT 60)

# The batched environment, baselines and evaluation over torch tensors.
add_executable(test_vecenv test_vecenv.cpp test_baselines.cpp test_cuda.cpp)
target_link_libraries(test_vecenv PRIVATE galopp_vecenv GTest::gtest_main)
if(OpenCV_FOUND)
  target_sources(test_vecenv PRIVATE test_inter_area.cpp)
endif()
gtest_discover_tests(test_vecenv DISCOVERY_TIMEOUT 120)

# Trainer.
add_executable(test_train test_train.cpp)
target_link_libraries(test_train PRIVATE galopp_train GTest::gtest_main)
gtest_discover_tests(test_train DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)

# Data-parallel training through the CLI launcher.
add_executable(test_distributed test_distributed.cpp)
target_link_libraries(test_distributed PRIVATE galopp_train GTest::gtest_main)
target_compile_definitions(test_distributed PRIVATE GALOPP_CLI_PATH="$<TARGET_FILE:galopp>")
add_dependencies(test_distributed galopp)
gtest_discover_tests(test_distributed DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)

if(TARGET galopp_hw)
  # Crazyflie side: CRTP codec, arena, transports (no torch), and the executor end to end
  # against galopp-cfsim.
  add_executable(test_hw test_hw_crtp.cpp test_hw_arena.cpp test_hw_transport.cpp)
  target_link_libraries(test_hw PRIVATE galopp_hw_link GTest::gtest_main)
  gtest_discover_tests(test_hw DISCOVERY_TIMEOUT 60)
  add_executable(test_hw_fly test_hw_fly.cpp)
  target_link_libraries(test_hw_fly PRIVATE galopp_hw GTest::gtest_main)
  target_compile_definitions(test_hw_fly PRIVATE GALOPP_CFSIM_PATH="$<TARGET_FILE:galopp-cfsim>")
  add_dependencies(test_hw_fly galopp-cfsim)
  gtest_discover_tests(test_hw_fly DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 180 LABELS hw_e2e)
endif()

find_package(GTest REQUIRED)
include(GoogleTest)

# Rules and core: no torch, quick to build.
add_executable(test_core test_rules.cpp test_config_maps.cpp)
target_link_libraries(test_core PRIVATE galopp_core GTest::gtest_main)
gtest_discover_tests(test_core DISCOVERY_TIMEOUT 60)

# The batched environment, baselines, the reference planner and evaluation over torch tensors.
add_executable(test_vecenv test_vecenv.cpp test_baselines.cpp test_planner.cpp test_cuda.cpp)
target_link_libraries(test_vecenv PRIVATE galopp_vecenv GTest::gtest_main)
if(OpenCV_FOUND)
  target_sources(test_vecenv PRIVATE test_inter_area.cpp)
endif()
gtest_discover_tests(test_vecenv DISCOVERY_TIMEOUT 120)

# Trainer, one file per component (network, GAE / loss / optimizers, the trainer, checkpoints,
# keep_best, CUDA graphs, checked writes and verified reads).
add_executable(test_train test_train_network.cpp test_train_loss.cpp test_train_trainer.cpp test_train_checkpoint.cpp
                          test_train_keep_best.cpp test_train_graphs.cpp test_train_files.cpp
                          test_train_multi_run.cpp)
target_link_libraries(test_train PRIVATE galopp_train GTest::gtest_main)
gtest_discover_tests(test_train DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)
# Properties of single discovered tests (after the discovery's include file, which defines them):
# the long learning check starts first and carries the label sanitize.sh leaves out.
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/test_properties.cmake)

# Data-parallel training through the CLI launcher.
# Data-parallel training (Gloo ranks through the Python module): python/tests/test_distributed.py.
target_compile_definitions(test_train PRIVATE GALOPP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# The command line: exit status and message of the built binary (tests/cli_expect.sh). Each
# command gets the arguments of a short run, so that a regression that runs ends quickly.
set(GALOPP_CLI_EXPECT ${CMAKE_CURRENT_SOURCE_DIR}/cli_expect.sh)
set(GALOPP_CLI_TMP ${CMAKE_CURRENT_BINARY_DIR}/cli_tmp)
set(GALOPP_SHORT_eval --policy rs --episodes 1 --quiet)
set(GALOPP_SHORT_bench --envs 1 --threads 1 --seconds 0.01 --out ${GALOPP_CLI_TMP})
set(GALOPP_SHORT_soak --envs 2 --env-steps 40 --check-every 10)
set(GALOPP_SHORT_train --stop-after 1 --no-eval --quiet --set device=cpu --set run_dir=${GALOPP_CLI_TMP}/train)
foreach(cmd eval bench soak train)
  add_test(NAME Cli.${cmd}RefusesAnUnknownSetKey
           COMMAND ${GALOPP_CLI_EXPECT} 2 "num_agentz.*galopp ${cmd}"
                   $<TARGET_FILE:galopp> ${cmd} --set num_agentz=3 --set map=small_room ${GALOPP_SHORT_${cmd}})
endforeach()
foreach(cmd eval bench soak)
  add_test(NAME Cli.${cmd}RefusesATrainKey
           COMMAND ${GALOPP_CLI_EXPECT} 2 "'lr'.*galopp ${cmd}"
                   $<TARGET_FILE:galopp> ${cmd} --set lr=0.1 --set map=small_room ${GALOPP_SHORT_${cmd}})
endforeach()
# Out-of-range options, a config that is no readable file, an unknown command or policy: exit 2
# with a message that names the value (docs/RELIABILITY.md).
foreach(bad "eval;--threads;100000" "eval;--threads;-1" "eval;--seed;-1" "eval;--max-envs;0" "eval;--episodes;0"
        "train;--stop-after;-1" "train;--nproc-per-node;0" "bench;--envs;0" "soak;--check-every;0")
  list(GET bad 0 cmd)
  list(GET bad 1 opt)
  list(GET bad 2 value)
  string(REGEX REPLACE "^--" "" name "${opt}")
  add_test(NAME Cli.${cmd}Refuses_${name}_${value}
           COMMAND ${GALOPP_CLI_EXPECT} 2 "${opt}"
                   $<TARGET_FILE:galopp> ${cmd} ${GALOPP_SHORT_${cmd}} ${opt} ${value} --set map=small_room)
endforeach()
add_test(NAME Cli.ConfigMustBeAReadableFile
         COMMAND ${GALOPP_CLI_EXPECT} 2 "--config"
                 $<TARGET_FILE:galopp> eval --config ${CMAKE_CURRENT_SOURCE_DIR} ${GALOPP_SHORT_eval})
# A result file that cannot be written (here: a file in /proc, which refuses new files even to
# root): the error names the path and the command exits 2, instead of "wrote" and exit 0.
add_test(NAME Cli.EvalJsonThatCannotBeWrittenExitsTwo
         COMMAND ${GALOPP_CLI_EXPECT} 2 "cannot write /proc/galopp_eval.json"
                 $<TARGET_FILE:galopp> eval ${GALOPP_SHORT_eval} --set map=small_room --json /proc/galopp_eval.json)
add_test(NAME Cli.UnknownCommandListsTheCommands
         COMMAND ${GALOPP_CLI_EXPECT} 2 "unknown command 'trian'.*eval, train, bench, soak"
                 $<TARGET_FILE:galopp> trian)
add_test(NAME Cli.UnknownPolicyListsEveryPolicy
         COMMAND ${GALOPP_CLI_EXPECT} 2 "policy 'foo'.*rs, rsec, gs, plan, galopp, galopp-sampled"
                 $<TARGET_FILE:galopp> eval --policy foo --set map=small_room --episodes 1 --quiet)
add_test(NAME Cli.EvalHelpListsEveryPolicy
         COMMAND ${GALOPP_CLI_EXPECT} 0 "Policies: rs, rsec, gs, plan, galopp, galopp-sampled"
                 $<TARGET_FILE:galopp> eval --help)
# The reference planner evaluates beside GS and prints its budget and what an env-step costs.
add_test(NAME Cli.EvalPlanPrintsItsBudgetAndCost
         COMMAND ${GALOPP_CLI_EXPECT} 0 "^plan: 8 candidates .* x depth 3 = 24 env-steps per env-step; [0-9.]+ ms per env-step"
                 $<TARGET_FILE:galopp> eval --policy gs --policy plan --plan-candidates 8 --plan-depth 3
                 --set map=small_room --set episode_length=10 --episodes 2 --quiet)
# Runs stacked in one process (--seeds, --run): each run in its own run_dir; runs that share a
# run_dir, or cannot share a learning phase, are refused naming what differs.
set(GALOPP_TINY_TRAIN --set map=small_room --set num_agents=2 --set num_anchors=1 --set sensing_range=5
    --set episode_length=20 --set num_envs=4 --set rollout_steps=10 --set total_env_steps=80 --set device=cpu
    --set tensorboard=off --no-eval --quiet)
add_test(NAME Cli.TrainSeedsStacksOneRunPerSeed
         COMMAND ${GALOPP_CLI_EXPECT} 0 "train: 2 runs done"
                 $<TARGET_FILE:galopp> train ${GALOPP_TINY_TRAIN} --set run_dir=${GALOPP_CLI_TMP}/stacked
                 --seeds 3,4 --overwrite)
add_test(NAME Cli.TrainStackedRunsSharingARunDirAreRefused
         COMMAND ${GALOPP_CLI_EXPECT} 2 "runs 0 and 1 share run_dir"
                 $<TARGET_FILE:galopp> train ${GALOPP_TINY_TRAIN} --set run_dir=${GALOPP_CLI_TMP}/shared
                 --run "seed=1" --run "seed=2")
add_test(NAME Cli.TrainStackedRunsOfOtherCadenceAreRefused
         COMMAND ${GALOPP_CLI_EXPECT} 2 "cannot be stacked with run 0.*num_envs: 4 vs 8"
                 $<TARGET_FILE:galopp> train ${GALOPP_TINY_TRAIN} --set run_dir=${GALOPP_CLI_TMP}/cadence
                 --run "run_dir=${GALOPP_CLI_TMP}/cadence/a" --run "num_envs=8 run_dir=${GALOPP_CLI_TMP}/cadence/b")
# galopp soak on the CPU: a short clean run exits 0; a corrupted invariant check exits 1.
add_test(NAME Cli.SoakShortRunExitsZero
         COMMAND ${GALOPP_CLI_EXPECT} 0 "\"invariant_violations\": 0"
                 $<TARGET_FILE:galopp> soak --set map=small_room --envs 4 --env-steps 2000 --check-every 50)
add_test(NAME Cli.SoakCorruptedCheckExitsOne
         COMMAND ${GALOPP_CLI_EXPECT} 1 "\"invariant_violations\": 1"
                 env GALOPP_SOAK_CORRUPT_CHECK=3
                 $<TARGET_FILE:galopp> soak --set map=small_room --envs 4 --env-steps 2000 --check-every 50)

# galopp-maps (no torch): a pool of floor plans as ASCII maps (read back by the tool), a summary
# line per plan; a refused key exits 2 naming it.
add_test(NAME Cli.MapsWritesAPoolOfFloorPlans
         COMMAND ${GALOPP_CLI_EXPECT} 0 "^rooms#2 +30 x 30 +free 0\\.[0-9]+ \\([0-9]+ cells\\) +rooms [0-9]+ +corridors 1"
                 $<TARGET_FILE:galopp-maps> --set map=rooms --count 3 --out ${GALOPP_CLI_TMP}/maps)
add_test(NAME Cli.MapsRefusesARoomSideMaxBelowTwiceTheMin
         COMMAND ${GALOPP_CLI_EXPECT} 2 "room_side_max' = '5'.*--set.*= 9"
                 $<TARGET_FILE:galopp-maps> --set map=rooms --set room_side_max=5)

if(TARGET galopp_hw)
  # Crazyflie side: CRTP codec, arena, transports (no torch), and the executor end to end
  # against galopp-cfsim.
  add_executable(test_hw test_hw_crtp.cpp test_hw_arena.cpp test_hw_transport.cpp)
  target_link_libraries(test_hw PRIVATE galopp_hw_link GTest::gtest_main)
  gtest_discover_tests(test_hw DISCOVERY_TIMEOUT 60)
  add_executable(test_hw_fly test_hw_fly.cpp)
  target_link_libraries(test_hw_fly PRIVATE galopp_hw GTest::gtest_main)
  target_compile_definitions(
    test_hw_fly PRIVATE GALOPP_CFSIM_PATH="$<TARGET_FILE:galopp-cfsim>" GALOPP_FLY_PATH="$<TARGET_FILE:galopp-fly>"
                        GALOPP_PATH="$<TARGET_FILE:galopp>" GALOPP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  add_dependencies(test_hw_fly galopp-cfsim galopp-fly galopp)
  gtest_discover_tests(test_hw_fly DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 180 LABELS hw_e2e)
  # `galopp fly ARGS` runs galopp-fly beside the binary (docs/HARDWARE.md).
  add_test(NAME Cli.FlyRunsGaloppFlyBesideTheBinary
           COMMAND ${GALOPP_CLI_EXPECT} 0 "^leg,grid_step,drone,role,r,c,x,y,z,duration_s,geofence"
                   $<TARGET_FILE:galopp> fly --policy gs --set num_agents=3 --set num_anchors=1 --steps 10 --dry-run)
endif()

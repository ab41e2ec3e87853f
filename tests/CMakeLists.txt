# One test file per component, each its own executable registered with ctest.
include(GoogleTest)

# lit_add_test(NAME SOURCES... [LIBS libs...] [TIMEOUT s] [SERIAL] [TIMING]): builds tests/NAME and registers its
# tests with ctest (TIMEOUT: a per-test limit above ctest's --timeout, for tests that train; SERIAL: each runs alone
# under ctest -j, for tests that compare latencies; TIMING: label `timing`, for tests whose threads, processes,
# clocks or DDS discovery a loaded machine could reorder: `ctest -L timing`, scripts/stress_tests.sh).
function(lit_add_test name)
  cmake_parse_arguments(T "SERIAL;TIMING" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE GTest::gtest_main ${T_LIBS})
  set(properties)
  if(T_TIMEOUT)
    list(APPEND properties TIMEOUT ${T_TIMEOUT})
  endif()
  if(T_SERIAL)
    list(APPEND properties RUN_SERIAL TRUE)
  endif()
  if(T_TIMING)
    list(APPEND properties LABELS timing)
  endif()
  if(properties)
    set(properties PROPERTIES ${properties})
  endif()
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60 ${properties})
endfunction()

lit_add_test(test_layers SOURCES test_layers.cpp LIBS lit_engine)
target_include_directories(test_layers PRIVATE ${PROJECT_SOURCE_DIR}/models/src)
lit_add_test(test_checkpoint SOURCES test_checkpoint.cpp LIBS lit_engine)
lit_add_test(test_threads SOURCES test_threads.cpp LIBS lit_engine TIMING)
lit_add_test(test_policy SOURCES test_policy.cpp LIBS lit_engine lit_cli opencv_core opencv_imgcodecs)
# the engine's command-line tools as child processes
lit_add_test(test_tools SOURCES test_tools.cpp LIBS lit_engine)
target_compile_definitions(test_tools PRIVATE LIT_CKPT_BIN="$<TARGET_FILE:lit-ckpt>" LIT_INFER_BIN="$<TARGET_FILE:lit-infer>")
add_dependencies(test_tools lit-ckpt lit-infer)
target_include_directories(test_policy PRIVATE ${PROJECT_SOURCE_DIR}/models/src)
if(LIT_WITH_TORCH)
  # TrainRun.PoliciesUseTheImage... trains four tiny policies (327 s in scripts/test.sh here; over 600 s on a loaded host)
  lit_add_test(test_train SOURCES test_train.cpp LIBS lit_train opencv_core opencv_imgcodecs hdf5::hdf5 hdf5::hdf5_cpp
               TIMEOUT 1500)
  # the data-parallel test runs the real lit-train with --nproc
  target_compile_definitions(test_train PRIVATE LIT_TRAIN_BIN="$<TARGET_FILE:lit-train>")
  add_dependencies(test_train lit-train)
  if(LIT_WITH_MUJOCO)
    # pretraining on scenes the simulator renders in the test
    lit_add_test(test_pretrain SOURCES test_pretrain.cpp LIBS lit_train lit_sim hdf5::hdf5 hdf5::hdf5_cpp)
  endif()
else()
  # a build without LibTorch says so in ctest's output instead of losing the trainer tests silently
  add_test(NAME TrainNotBuilt COMMAND sh -c "echo 'test_train not built: configured with LIT_WITH_TORCH=OFF (no LibTorch found)'; exit 77")
  set_tests_properties(TrainNotBuilt PROPERTIES SKIP_RETURN_CODE 77)
endif()
# fuzz regressions: each libFuzzer target's entry point, built normally with a replay main, runs every input of
# its checked-in corpus (seeds and every crash found so far) under ctest; the sanitizer suites run them too
function(lit_add_fuzz_replay target)
  cmake_parse_arguments(F "" "" "LIBS;INCLUDES" ${ARGN})
  add_executable(replay_${target} fuzz/${target}.cpp fuzz/replay.cpp)
  target_include_directories(replay_${target} PRIVATE ${PROJECT_SOURCE_DIR}/models/src ${F_INCLUDES})
  target_link_libraries(replay_${target} PRIVATE ${F_LIBS})
  add_test(NAME FuzzReplay.${target} COMMAND replay_${target} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${target})
  set_tests_properties(FuzzReplay.${target} PROPERTIES ENVIRONMENT OMP_NUM_THREADS=1)
endfunction()
lit_add_fuzz_replay(fuzz_checkpoint LIBS lit_engine)
lit_add_fuzz_replay(fuzz_image LIBS lit_engine)
if(LIT_WITH_DDS AND LIT_WITH_FASTDDS)
  # FuzzedDataProvider.h ships with clang's runtime (libclang-rt-dev), not with GCC
  file(GLOB fuzzer_header_dirs /usr/lib/llvm-*/lib/clang/*/include)
  find_path(LIT_FUZZED_DATA_PROVIDER_DIR fuzzer/FuzzedDataProvider.h PATHS ${fuzzer_header_dirs})
  if(LIT_FUZZED_DATA_PROVIDER_DIR)
    # only that header: clang's own stddef.h and friends next to it must not reach GCC
    file(COPY ${LIT_FUZZED_DATA_PROVIDER_DIR}/fuzzer/FuzzedDataProvider.h DESTINATION ${CMAKE_CURRENT_BINARY_DIR}/fuzzer_include/fuzzer)
    lit_add_fuzz_replay(fuzz_request LIBS lit_server fastrtps
      INCLUDES ${PROJECT_SOURCE_DIR}/idl/src ${CMAKE_CURRENT_BINARY_DIR}/fuzzer_include)
  else()
    add_test(NAME FuzzReplay.fuzz_request COMMAND sh -c "echo 'fuzz_request replay not built: no fuzzer/FuzzedDataProvider.h (install libclang-rt-dev)'; exit 77")
    set_tests_properties(FuzzReplay.fuzz_request PROPERTIES SKIP_RETURN_CODE 77)
  endif()
endif()
if(LIT_WITH_DDS AND LIT_WITH_FASTDDS)
  # the Fast DDS adapter's encoding against fastddsgen's golden bytes
  lit_add_test(test_wire SOURCES test_wire.cpp LIBS lit_wire fastrtps fastcdr TIMING)
  target_include_directories(test_wire PRIVATE ${PROJECT_SOURCE_DIR}/idl/src)
  target_compile_definitions(test_wire PRIVATE LIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
if(LIT_WITH_DDS AND LIT_WITH_CYCLONE)
  # the Cyclone adapter's C-struct conversions, both directions, against the same golden bytes
  lit_add_test(test_wire_cyclone SOURCES test_wire_cyclone.cpp LIBS lit_wire CycloneDDS::ddsc TIMING)
  target_include_directories(test_wire_cyclone PRIVATE ${PROJECT_BINARY_DIR}/idl/gen)
  target_compile_definitions(test_wire_cyclone PRIVATE LIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
if(LIT_WITH_DDS)
  lit_add_test(test_batcher SOURCES test_batcher.cpp LIBS lit_server TIMING)
  lit_add_test(test_prepare_pool SOURCES test_prepare_pool.cpp LIBS lit_server TIMING)
  lit_add_test(test_dedup SOURCES test_dedup.cpp LIBS lit_server TIMING)
  lit_add_test(test_registry SOURCES test_registry.cpp LIBS lit_server TIMING)
  lit_add_test(test_server_config SOURCES test_server_config.cpp LIBS lit_server)
  lit_add_test(test_monitoring SOURCES test_monitoring.cpp LIBS lit_server yaml-cpp TIMING)
  lit_add_test(test_broker SOURCES test_broker.cpp LIBS lit_client TIMING)
  lit_add_test(test_client SOURCES test_client.cpp LIBS lit_client TIMING)
endif()
# real processes on both vendors: a single-vendor build (LIT_WITH_FASTDDS or LIT_WITH_CYCLONE off) says so instead
# (scripts/build_single_vendor.sh checks those builds)
set(LIT_WITH_BOTH_VENDORS OFF)
if(LIT_WITH_DDS AND LIT_WITH_FASTDDS AND LIT_WITH_CYCLONE)
  set(LIT_WITH_BOTH_VENDORS ON)
elseif(LIT_WITH_DDS)
  add_test(NAME DdsIntegrationNotBuilt COMMAND sh -c "echo 'integration tests not built: they need both DDS vendors (LIT_WITH_FASTDDS and LIT_WITH_CYCLONE)'; exit 77")
  set_tests_properties(DdsIntegrationNotBuilt PROPERTIES SKIP_RETURN_CODE 77)
endif()
if(LIT_WITH_BOTH_VENDORS)
  # real lit-server processes on loopback; each test on its own domain so ctest -j works
  # test_faults: kills, dead clients, overload, broken checkpoints; test_delivery: replica failover, a starved server;
  # test_security: DDS Security with a keystore
  # from scripts/make_keystore.sh, and `stranger`, a participant outside it
  add_executable(stranger integration/stranger.cpp)
  target_link_libraries(stranger PRIVATE lit_wire)
  foreach(t test_server_loopback test_faults test_delivery test_fairness test_security test_metrics test_c_client)
    set(serial)
    if(t STREQUAL test_fairness)
      set(serial SERIAL)
    endif()
    lit_add_test(${t} SOURCES integration/${t}.cpp LIBS lit_server lit_client fastrtps ${serial} TIMING)
    target_compile_definitions(${t} PRIVATE LIT_SERVER_BIN="$<TARGET_FILE:lit-server>"
      LIT_LOAD_BIN="$<TARGET_FILE:lit-load>" LIT_CLIENT_BIN="$<TARGET_FILE:lit-client>" LIT_ADMIN_BIN="$<TARGET_FILE:lit-admin>"
      LIT_ECHO_BIN="$<TARGET_FILE:lit-echo>" LIT_STRANGER_BIN="$<TARGET_FILE:stranger>" LIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    add_dependencies(${t} lit-server lit-load lit-client lit-admin lit-echo stranger)
  endforeach()
  # the TorchScript backend in a real server, its chunks against PyTorch's own (modules made at test time by
  # tests/torchscript/modules.py with python3-torch)
  if(LIT_WITH_TORCHSCRIPT)
    find_program(LIT_TORCH_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
    execute_process(COMMAND ${LIT_TORCH_PYTHON3} -c "import torch" RESULT_VARIABLE lit_python_torch OUTPUT_QUIET ERROR_QUIET)
    if(lit_python_torch EQUAL 0)
      lit_add_test(test_torchscript SOURCES integration/test_torchscript.cpp LIBS lit_server lit_client fastrtps TIMING)
      target_compile_definitions(test_torchscript PRIVATE LIT_SERVER_BIN="$<TARGET_FILE:lit-server>")
      add_dependencies(test_torchscript lit-server)
    else()
      add_test(NAME TorchScriptNotRun COMMAND sh -c "echo 'test_torchscript needs /usr/bin/python3 with python3-torch (scripts/setup.sh)'; exit 77")
      set_tests_properties(TorchScriptNotRun PROPERTIES SKIP_RETURN_CODE 77)
    endif()
  endif()
  # test_operator: ports, reloads and start-up as an operator meets them; it runs only lit-server and lit-admin
  lit_add_test(test_operator SOURCES integration/test_operator.cpp LIBS lit_server lit_client fastrtps TIMING)
  target_compile_definitions(test_operator PRIVATE LIT_SERVER_BIN="$<TARGET_FILE:lit-server>"
    LIT_ADMIN_BIN="$<TARGET_FILE:lit-admin>")
  add_dependencies(test_operator lit-server lit-admin)
  target_link_libraries(test_operator PRIVATE PkgConfig::HTTPLIB)  # the test's own HTTP client
  target_link_libraries(test_metrics PRIVATE PkgConfig::HTTPLIB)  # the test's own HTTP client
  # a robot's own Cyclone reader of the metadata, from idlc's types
  target_link_libraries(test_server_loopback PRIVATE CycloneDDS::ddsc)
  target_include_directories(test_server_loopback PRIVATE ${PROJECT_BINARY_DIR}/idl/gen)
  target_link_libraries(test_fairness PRIVATE opencv_core opencv_imgcodecs)
  # the C robot of examples/c_client, which shares no code with the server
  target_compile_definitions(test_c_client PRIVATE LIT_C_ROBOT_BIN="$<TARGET_FILE:lit-c-robot>")
  add_dependencies(test_c_client lit-c-robot)
  # openpi clients over the WebSocket front end: a Python client written from openpi's protocol, with Debian's
  # python3-websockets, python3-msgpack and python3-numpy (the system interpreter: a pyenv one lacks them)
  find_program(LIT_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(LIT_SYSTEM_PYTHON3)
    execute_process(COMMAND ${LIT_SYSTEM_PYTHON3} -c "import websockets, msgpack, numpy" RESULT_VARIABLE lit_openpi_deps
                    OUTPUT_QUIET ERROR_QUIET)
  endif()
  if(LIT_SYSTEM_PYTHON3 AND lit_openpi_deps EQUAL 0)
    add_test(NAME OpenpiFrontEnd COMMAND ${LIT_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/openpi/test_openpi.py
             $<TARGET_FILE:lit-server> $<TARGET_FILE:lit-infer> $<TARGET_FILE:lit-ckpt> ${PROJECT_SOURCE_DIR} 150)
    set_tests_properties(OpenpiFrontEnd PROPERTIES TIMEOUT 240 LABELS timing)
  else()
    add_test(NAME OpenpiFrontEnd COMMAND sh -c "echo 'needs /usr/bin/python3 with python3-websockets python3-msgpack python3-numpy (scripts/setup.sh)'; exit 77")
  endif()
  set_tests_properties(OpenpiFrontEnd PROPERTIES SKIP_RETURN_CODE 77)
  # server and robot in two network namespaces joined by a veth pair: network profiles of both vendors, the
  # discovery server, a partition and heal, a bandwidth-limited link; skipped (77) where netns is not permitted
  add_test(NAME NetworkPath COMMAND bash ${PROJECT_SOURCE_DIR}/tests/network_path.sh ${CMAKE_BINARY_DIR} 151)
  set_tests_properties(NetworkPath PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 240 LABELS timing)
  # the installed package: cmake --install, an out-of-tree robot built against it (CMake and pkg-config), run
  # against the installed lit-server (tests/install_package.sh)
  # (skipped in sanitizer builds: their static libraries need the sanitizer runtime in the robot's link too)
  add_test(NAME InstallPackage COMMAND bash ${PROJECT_SOURCE_DIR}/tests/install_package.sh ${CMAKE_BINARY_DIR}
    ${PROJECT_SOURCE_DIR} 176 "${LIT_SANITIZE}")
  set_tests_properties(InstallPackage PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  add_test(NAME DebianPackages COMMAND bash ${PROJECT_SOURCE_DIR}/tests/debian_packages.sh ${CMAKE_BINARY_DIR}
    ${PROJECT_SOURCE_DIR} 177 "${LIT_SANITIZE}")
  set_tests_properties(DebianPackages PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  # the Python binding against a real lit-server (not in sanitizer builds: python itself is not instrumented)
  if(LIT_WITH_PYTHON AND NOT LIT_SANITIZE)
    add_test(NAME PythonClient COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/python/test_client.py
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(PythonClient PROPERTIES TIMEOUT 300 LABELS timing ENVIRONMENT
      "PYTHONPATH=${PROJECT_BINARY_DIR}/python;LIT_SERVER_BIN=$<TARGET_FILE:lit-server>;LIT_INFER_BIN=$<TARGET_FILE:lit-infer>")
  else()
    # said in ctest's output, so a build that lost the binding skips visibly (.ci/allowed_skips)
    add_test(NAME PythonClientNotRun COMMAND sh -c "echo 'PythonClient not run: LIT_WITH_PYTHON is off or this is a sanitizer build'; exit 77")
    set_tests_properties(PythonClientNotRun PROPERTIES SKIP_RETURN_CODE 77)
  endif()
  if(LIT_WITH_TORCH AND NOT LIT_SANITIZE)
    # README.md's "first hour" block, run as written (it names build/..., the folder scripts/build.sh uses,
    # so a sanitizer build would only run the Release binaries again)
    add_test(NAME FirstHour COMMAND bash ${PROJECT_SOURCE_DIR}/tests/first_hour.sh 147)
    set_tests_properties(FirstHour PROPERTIES TIMEOUT 300)
  endif()
endif()
if(LIT_WITH_MUJOCO)
  # the MuJoCo benchmark: tiny images and state-only rollouts keep these fast
  foreach(t test_sim_env test_sim_tasks test_sim_perturb test_sim_dataset test_sim_eval test_sim_pretrain test_sim_intervene
            test_sim_seeds)
    lit_add_test(${t} SOURCES ${t}.cpp LIBS lit_sim)
  endforeach()
  target_link_libraries(test_sim_dataset PRIVATE ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
  target_link_libraries(test_sim_pretrain PRIVATE ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
  target_link_libraries(test_sim_eval PRIVATE opencv_core opencv_imgcodecs opencv_videoio)
  target_link_libraries(test_sim_intervene PRIVATE opencv_core opencv_imgcodecs)
  # the resume test kills and reruns the real lit-sim; test_sim_tools runs each of its subcommands once
  lit_add_test(test_sim_tools SOURCES test_sim_tools.cpp LIBS lit_sim opencv_core opencv_imgcodecs opencv_imgproc)
  target_link_libraries(test_sim_tools PRIVATE ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
  foreach(t test_sim_eval test_sim_tools)
    target_compile_definitions(${t} PRIVATE LIT_SIM_BIN="$<TARGET_FILE:lit-sim>")
    add_dependencies(${t} lit-sim)
  endforeach()
  if(LIT_WITH_BOTH_VENDORS)
    # the same episodes through a real lit-server on loopback
    lit_add_test(test_sim_remote SOURCES test_sim_remote.cpp LIBS lit_sim_remote lit_server TIMING)
    target_compile_definitions(test_sim_remote PRIVATE LIT_SERVER_BIN="$<TARGET_FILE:lit-server>")
    add_dependencies(test_sim_remote lit-server)
  endif()
endif()

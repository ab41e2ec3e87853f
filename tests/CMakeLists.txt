# One test file per component, each its own executable registered with ctest.
include(GoogleTest)

# lit_add_test(NAME SOURCES... [LIBS libs...]): builds tests/NAME and registers its tests with ctest.
function(lit_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE GTest::gtest_main ${T_LIBS})
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60)
endfunction()

lit_add_test(test_layers SOURCES test_layers.cpp LIBS lit_engine)
target_include_directories(test_layers PRIVATE ${PROJECT_SOURCE_DIR}/models/src)
lit_add_test(test_checkpoint SOURCES test_checkpoint.cpp LIBS lit_engine)
lit_add_test(test_policy SOURCES test_policy.cpp LIBS lit_engine opencv_core opencv_imgcodecs)
target_include_directories(test_policy PRIVATE ${PROJECT_SOURCE_DIR}/models/src)
if(LIT_WITH_TORCH)
  lit_add_test(test_train SOURCES test_train.cpp LIBS lit_train opencv_core opencv_imgcodecs)
  target_include_directories(test_train PRIVATE ${PROJECT_SOURCE_DIR}/models/src)
  # the data-parallel test runs the real lit-train with --nproc
  target_compile_definitions(test_train PRIVATE LIT_TRAIN_BIN="$<TARGET_FILE:lit-train>")
  add_dependencies(test_train lit-train)
endif()
if(LIT_WITH_DDS)
  lit_add_test(test_batcher SOURCES test_batcher.cpp LIBS lit_server)
  lit_add_test(test_registry SOURCES test_registry.cpp LIBS lit_server)
  lit_add_test(test_broker SOURCES test_broker.cpp LIBS lit_client)
  # real lit-server processes on loopback; each test on its own domain so ctest -j works
  # test_faults: kills, dead clients, overload, broken checkpoints; test_security: DDS Security with a keystore
  # from scripts/make_keystore.sh, and `stranger`, a participant outside it
  add_executable(stranger integration/stranger.cpp)
  target_link_libraries(stranger PRIVATE lit_wire)
  foreach(t test_server_loopback test_faults test_security)
    lit_add_test(${t} SOURCES integration/${t}.cpp LIBS lit_server lit_client fastrtps)
    target_compile_definitions(${t} PRIVATE LIT_SERVER_BIN="$<TARGET_FILE:lit-server>"
      LIT_LOAD_BIN="$<TARGET_FILE:lit-load>" LIT_CLIENT_BIN="$<TARGET_FILE:lit-client>" LIT_ADMIN_BIN="$<TARGET_FILE:lit-admin>"
      LIT_STRANGER_BIN="$<TARGET_FILE:stranger>" LIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    add_dependencies(${t} lit-server lit-load lit-client lit-admin stranger)
  endforeach()
endif()
if(LIT_WITH_MUJOCO)
  # the MuJoCo benchmark: tiny images and state-only rollouts keep these fast
  foreach(t test_sim_env test_sim_tasks test_sim_perturb test_sim_dataset test_sim_eval)
    lit_add_test(${t} SOURCES ${t}.cpp LIBS lit_sim)
  endforeach()
  target_link_libraries(test_sim_dataset PRIVATE ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
  target_link_libraries(test_sim_eval PRIVATE opencv_core opencv_imgcodecs opencv_videoio)
  # the resume test kills and reruns the real lit-sim
  target_compile_definitions(test_sim_eval PRIVATE LIT_SIM_BIN="$<TARGET_FILE:lit-sim>")
  add_dependencies(test_sim_eval lit-sim)
  if(LIT_WITH_DDS)
    # the same episodes through a real lit-server on loopback
    lit_add_test(test_sim_remote SOURCES test_sim_remote.cpp LIBS lit_sim_remote lit_server)
    target_compile_definitions(test_sim_remote PRIVATE LIT_SERVER_BIN="$<TARGET_FILE:lit-server>")
    add_dependencies(test_sim_remote lit-server)
  endif()
endif()

# lit_sim: the MuJoCo tabletop (scene, env, tasks, planners, expert, perturbations, dataset, episode loop); lit-sim: its tool.
add_library(lit_sim
  scene.cpp
  env.cpp
  tasks.cpp
  planner.cpp
  expert.cpp
  perturb.cpp
  dataset.cpp
  collect.cpp
  pretrain_data.cpp
  eval.cpp
  seeds.cpp
  report.cpp
  intervene.cpp
)
target_include_directories(lit_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS})
target_link_libraries(lit_sim
  PUBLIC lit_engine mujoco::mujoco nlohmann_json::nlohmann_json
  PRIVATE OpenGL::EGL opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})

add_executable(lit-sim main.cpp)
target_link_libraries(lit-sim PRIVATE lit_sim lit_cli opencv_core opencv_imgproc opencv_imgcodecs)

# lit-sim eval: the robots as clients of lit-server, when the DDS client library is built
if(LIT_WITH_DDS)
  add_library(lit_sim_remote remote.cpp)
  target_link_libraries(lit_sim_remote PUBLIC lit_sim lit_client)
  target_link_libraries(lit-sim PRIVATE lit_sim_remote)
  target_compile_definitions(lit-sim PRIVATE LIT_SIM_REMOTE)
endif()

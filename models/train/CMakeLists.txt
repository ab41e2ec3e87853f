# lit_train: the LibTorch trainer of the LIT policy (docs/training.md); lit-train is its command line.
add_library(lit_train
  train_config.cpp
  batch.cpp
  dataset.cpp
  synthetic.cpp
  attention.cpp
  precision.cpp
  model.cpp
  resume.cpp
  trainer.cpp
  pretrain.cpp
  report.cpp
  distributed.cpp
  probe.cpp
)
target_include_directories(lit_train PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})  # the engine only through its public headers
target_link_libraries(lit_train
  PUBLIC lit_engine ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json
  PRIVATE hdf5::hdf5 hdf5::hdf5_cpp opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp spdlog::spdlog)

add_executable(lit-train main.cpp)
target_link_libraries(lit-train PRIVATE lit_train lit_cli spdlog::spdlog)

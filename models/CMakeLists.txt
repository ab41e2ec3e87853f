# lit_image: image header sizes (lit/image.h), no dependencies: the engine checks them before decoding, the
# wire's request check on arrival (clients and server), without the wire linking the engine
add_library(lit_image src/image.cpp)
target_include_directories(lit_image PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)

# lit_types: what a robot sends and gets back (lit/observation.h) and the one exception type (lit/error.h),
# header-only, shared by the engine, the client library and the server: a client needs no engine header
add_library(lit_types INTERFACE)
target_include_directories(lit_types INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(lit_types INTERFACE nlohmann_json::nlohmann_json)  # lit/quote.h

# lit_engine: checkpoint format, preprocessing and the Eigen forward pass of the LIT policy.
add_library(lit_engine
  src/config.cpp
  src/checkpoint.cpp
  src/tokenizer.cpp
  src/preprocess.cpp
  src/layers.cpp
  src/bf16.cpp
  src/weights.cpp
  src/forward.cpp
  src/noise.cpp
  src/policy.cpp
  src/random_init.cpp
  src/threads.cpp
)
target_include_directories(lit_engine
  PUBLIC include
  PRIVATE src)
target_link_libraries(lit_engine
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE lit_image opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp)
# oneDNN (libdnnl-dev) for `precision: bf16`; without it the engine is fp32 only and says so when asked for bf16
find_package(dnnl CONFIG QUIET)
if(dnnl_FOUND)
  target_link_libraries(lit_engine PRIVATE DNNL::dnnl)
  target_compile_definitions(lit_engine PRIVATE LIT_WITH_DNNL=1)
else()
  message(STATUS "oneDNN (libdnnl-dev) not found: the engine runs fp32 only")
endif()
if(LIT_OPENMP)
  target_link_libraries(lit_engine PUBLIC OpenMP::OpenMP_CXX)
else()
  target_compile_options(lit_engine PRIVATE -Wno-unknown-pragmas)
endif()

add_executable(lit-ckpt tools/lit_ckpt.cpp)
target_link_libraries(lit-ckpt PRIVATE lit_engine lit_cli)

add_executable(lit-infer tools/lit_infer.cpp)
target_link_libraries(lit-infer PRIVATE lit_engine lit_cli opencv_core opencv_imgproc opencv_imgcodecs)

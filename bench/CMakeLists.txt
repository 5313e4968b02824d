# Benchmark executables (scripts/bench runs them): one per area, bench/<area>_bench.cpp, each printing JSON rows
# in the schema of docs/PERFORMANCE.md. Built with the project, run only by scripts/bench.
file(GLOB FOVEA_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(source IN LISTS FOVEA_BENCH_SOURCES)
  get_filename_component(area ${source} NAME_WE)
  add_executable(fovea_${area} ${source})
  target_include_directories(fovea_${area} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(fovea_${area} PRIVATE fovea_fw opencv_imgcodecs)  # baselines: cv::imdecode
  fovea_target(fovea_${area})
endforeach()

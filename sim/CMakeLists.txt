# sim: the FE world. Depends on no other Acus module.
add_library(acus_sim
  core/pose.cpp
  tet_mesh.cpp
  box_phantom.cpp
  model.cpp
  simulation.cpp
  tet_fem.cpp
  fork_join.cpp
  tissue_solver.cpp
  probe.cpp
  mesh_io.cpp
  timoshenko_beam.cpp
  needle_catalogue.cpp
  constraint_solver.cpp
  collision.cpp
  needle_tissue.cpp
)
target_include_directories(acus_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(acus_sim PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE acus::cholmod acus::bullet tomlplusplus::tomlplusplus)
acus_precompile(acus_sim sim)

# app: the composition root (scenario loading, session wiring, GUI, offscreen, command line).

# ImGui's OpenGL3 backend recompiled with a custom loader (the one inside libimgui.a binds GL
# through libGL's GLX and fails under OSMesa). Linked before imgui so its symbols win.
add_library(acus_imgui_gl3 STATIC imgui_gl3_backend.cpp)
target_include_directories(acus_imgui_gl3 PRIVATE ${IMGUI_BACKEND_SOURCE_DIR} ${IMGUI_INCLUDEDIR}/backends)
target_link_libraries(acus_imgui_gl3 PUBLIC PkgConfig::IMGUI)
target_compile_options(acus_imgui_gl3 PRIVATE -Wno-unused-parameter)

add_library(acus_app_core
  scenario.cpp
  session.cpp
  assistants.cpp
  gl_context.cpp
  ui.cpp
  overlays.cpp
  slice_view.cpp
  ct_imaging.cpp
  frame.cpp
  commands.cpp
  sim_runner.cpp
  teleop_commands.cpp
  experiment.cpp
  plot.cpp
  csv.cpp
  run_export.cpp
  experiments/registry.cpp
  experiments/truth_world.cpp
  experiments/inverse_fe_tracking.cpp
  experiments/force_events.cpp
  score.cpp
  recording.cpp
  teleop_rig.cpp
  replay_commands.cpp
  experiments/dorileo_steering.cpp
  experiments/moreira_curvature.cpp
  ct_command.cpp
  us_command.cpp
  experiments/cem_planning.cpp
  experiments/chang_workflow.cpp
  igtl_receiver.cpp
  igtl_server.cpp
  igtl_session.cpp
)
target_include_directories(acus_app_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(acus_app_core
  PUBLIC acus_render acus_guidance acus_devices acus_sim
  PRIVATE acus::openigtlink tomlplusplus::tomlplusplus acus_imgui_gl3 PkgConfig::IMGUI glfw PkgConfig::OSMESA
          acus::opencv acus::plplot nlohmann_json::nlohmann_json)
acus_precompile(acus_app_core library)

# shipped assets (scenarios, meshes) are found in the source tree when not in the working dir
target_compile_definitions(acus_app_core PRIVATE ACUS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(acus main.cpp)
target_link_libraries(acus PRIVATE acus_app_core CLI11::CLI11 acus::opencv)
target_compile_definitions(acus PRIVATE ACUS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Tests mirror the source: tests/<module>/<file>_test.cpp, one GoogleTest binary per module.
include(GoogleTest)

function(acus_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    ACUS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    ACUS_BINARY="$<TARGET_FILE:acus>")
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60)
  # precompiled headers (cmake/AcusPrecompiledHeaders.cmake) pay off from about 4 sources
  list(LENGTH T_SOURCES _n)
  if(_n GREATER_EQUAL 4)
    acus_precompile(${name} test)
  endif()
endfunction()

acus_test(sim_tests
  SOURCES sim/box_phantom_test.cpp sim/tet_mesh_test.cpp sim/triple_buffer_test.cpp
          sim/simulation_test.cpp sim/tissue_solver_test.cpp
          sim/mesh_io_test.cpp sim/timoshenko_beam_test.cpp
          sim/constraint_solver_test.cpp sim/collision_test.cpp sim/needle_tissue_test.cpp
          sim/needle_bevel_test.cpp sim/tip_jacobian_test.cpp sim/fork_join_test.cpp
  LIBS acus_sim)
acus_test(devices_tests
  SOURCES devices/em_tracker_test.cpp devices/crc32_test.cpp devices/teleop_packet_test.cpp
          devices/haptic_master_test.cpp devices/needle_driver_test.cpp
          devices/teleop_safety_test.cpp devices/device_loop_test.cpp
          devices/udp_transport_test.cpp devices/force_sensor_test.cpp
          devices/needle_force_source_test.cpp
          devices/raven_arm_test.cpp
  LIBS acus_devices ZLIB::ZLIB)
acus_test(guidance_tests
  SOURCES guidance/straight_line_test.cpp guidance/inverse_fe_tracking_test.cpp
          guidance/force_events_test.cpp guidance/dorileo_steering_test.cpp
          guidance/moreira_curvature_test.cpp
          guidance/cem_planning_test.cpp
  LIBS acus_guidance)
acus_test(imaging_tests  # issue 8: simulated CT, export, segmentation and registration
  SOURCES devices/ct_scanner_test.cpp devices/ct_export_test.cpp
          guidance/ct_registration_test.cpp guidance/ct_needle_test.cpp app/ct_command_test.cpp
          devices/ultrasound_test.cpp guidance/us_tip_detection_test.cpp app/us_command_test.cpp
          app/ct_imaging_test.cpp
  LIBS acus_app_core acus::gdcm)
add_dependencies(imaging_tests acus)
acus_test(render_tests SOURCES render/section_test.cpp render/colormap_test.cpp render/huge_mesh_test.cpp
          LIBS acus_render)
acus_test(app_tests
  SOURCES app/scenario_test.cpp app/cli_test.cpp app/screenshot_test.cpp app/sim_runner_test.cpp
          app/teleop_cli_test.cpp app/ui_test.cpp app/session_test.cpp app/frame_test.cpp
          app/huge_mesh_screenshot_test.cpp
          app/experiment_test.cpp app/force_events_experiment_test.cpp
          app/score_test.cpp app/recording_test.cpp app/teleop_session_test.cpp
          app/dorileo_experiment_test.cpp
          app/moreira_experiment_test.cpp
          app/assistant_session_test.cpp
          app/cem_planning_experiment_test.cpp
          app/chang_workflow_experiment_test.cpp
          app/igtl_server_test.cpp
          app/run_export_test.cpp app/csv_test.cpp app/plot_test.cpp
  LIBS acus_app_core acus::opencv nlohmann_json::nlohmann_json PkgConfig::IMGUI acus::openigtlink)
add_dependencies(app_tests acus)

add_subdirectory(bench)
add_subdirectory(fuzz)

# The experiments' whole protocols take minutes each: under the label `slow`
# (ctest -L slow). Each must finish and print its JSON report.
add_test(NAME experiment.inverse_fe_tracking
         COMMAND acus experiment inverse-fe-tracking --runs 1 --json
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(experiment.inverse_fe_tracking PROPERTIES LABELS slow TIMEOUT 1800
                     PASS_REGULAR_EXPRESSION "\"experiment\": \"inverse-fe-tracking\"")
add_test(NAME experiment.cem_planning COMMAND acus experiment cem-planning --runs 1 --json
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(experiment.cem_planning PROPERTIES LABELS slow TIMEOUT 1800
                     PASS_REGULAR_EXPRESSION "\"experiment\": \"cem-planning\"")
add_test(NAME experiment.chang_workflow COMMAND acus experiment chang-workflow --runs 1 --json
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(experiment.chang_workflow PROPERTIES LABELS slow TIMEOUT 3600
                     PASS_REGULAR_EXPRESSION "\"experiment\": \"chang-workflow\"")

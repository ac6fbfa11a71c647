# guidance: assistance algorithms. Depends on devices and sim.
add_library(acus_guidance
  straight_line.cpp
  inverse_fe_tracking.cpp
  force_events.cpp
  dorileo_steering.cpp
  moreira_curvature.cpp
  ct_segmentation.cpp
  ct_registration.cpp
  ct_needle.cpp
  cem_planning.cpp
  us_tip_detection.cpp
)
target_link_libraries(acus_guidance PUBLIC acus_devices acus_sim)
target_link_libraries(acus_guidance PRIVATE acus::opencv)  # guidance/us_tip_detection.cpp
acus_precompile(acus_guidance library)

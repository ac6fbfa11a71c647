# guidance: assistance algorithms. Depends on devices and sim.
add_library(acus_guidance
  straight_line.cpp
  moreira_curvature.cpp
)
target_link_libraries(acus_guidance PUBLIC acus_devices acus_sim)

# render: draws snapshots into a GL 3.3 core context it does not create. Depends on sim.
# No OpenGL library is linked: every gl* call goes through the loader in gl_api.h.
add_library(acus_render
  gl_api.cpp
  colormap.cpp
  section.cpp
  decimate.cpp
  renderer.cpp
)
target_link_libraries(acus_render PUBLIC acus_sim)
acus_precompile(acus_render library)

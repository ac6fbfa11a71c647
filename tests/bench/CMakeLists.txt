# Google Benchmark microbenchmarks (not part of ctest: run build/tests/bench/acus_bench).
add_executable(acus_bench EXCLUDE_FROM_ALL sim_bench.cpp constraint_bench.cpp guidance_bench.cpp)
target_link_libraries(acus_bench PRIVATE acus_sim acus_app_core benchmark::benchmark
                      benchmark::benchmark_main)
target_compile_definitions(acus_bench PRIVATE ACUS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Per-step timings of the tissue solver on a scenario, for profiling (callgrind) and for
# choosing the refactorisation policy: build/tests/bench/acus_tissue_profile SCENARIO --help
add_executable(acus_tissue_profile EXCLUDE_FROM_ALL tissue_profile.cpp)
target_link_libraries(acus_tissue_profile PRIVATE acus_sim acus_app_core)
target_compile_definitions(acus_tissue_profile PRIVATE ACUS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Tests of the tissue solver's fast paths (closed-form co-rotated stiffness, matrix-free
# product, Newton rotation extraction, the shared element pass); part of ctest.
acus_test(tissue_fast_path_tests SOURCES tissue_fast_path_test.cpp LIBS acus_sim)

# Costs of the CD-stage geometric queries (sim/collision.h) at bench-tissue size; only acus_sim
# and Google Benchmark, not part of ctest: build/tests/bench/acus_collision_bench
add_executable(acus_collision_bench EXCLUDE_FROM_ALL collision_bench.cpp)
target_link_libraries(acus_collision_bench PRIVATE acus_sim benchmark::benchmark
                      benchmark::benchmark_main)

# Teleoperation over loopback UDP: master read → slave command applied, round trip, and the
# 1 kHz device loop's period, alone and while the simulation steps on the other core (not part
# of ctest: run build/tests/bench/acus_teleop_bench).
add_executable(acus_teleop_bench EXCLUDE_FROM_ALL teleop_bench.cpp)
target_link_libraries(acus_teleop_bench PRIVATE acus_devices acus_app_core benchmark::benchmark
                      benchmark::benchmark_main)
target_compile_definitions(acus_teleop_bench PRIVATE ACUS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Per-step trace of the needle–tissue step (issue 4 item 6) after the scenario's warm-up, for
# profiling (callgrind): build/tests/bench/acus_needle_profile SCENARIO --help
add_executable(acus_needle_profile EXCLUDE_FROM_ALL needle_profile.cpp)
target_link_libraries(acus_needle_profile PRIVATE acus_sim acus_app_core)

# The UI frame (3D view, panels, slice views, offscreen) of a scenario's mesh in made-up states,
# without simulating it (issue 5, a huge mesh; not part of ctest):
# build/tests/bench/acus_frame_profile tests/bench/scenarios/frame-300k.toml --frames 20
add_executable(acus_frame_profile EXCLUDE_FROM_ALL frame_profile.cpp)
target_link_libraries(acus_frame_profile PRIVATE acus_sim acus_app_core PkgConfig::IMGUI)

# The benchmarks and profiling tools are not part of the default build (`make test` does not
# need them; they cost about 2 minutes of its build): `cmake --build build --target benchmarks`
# or `make benchmarks` builds them.
add_custom_target(benchmarks DEPENDS acus_bench acus_tissue_profile acus_collision_bench
                  acus_teleop_bench acus_needle_profile acus_frame_profile)

# Fuzzing of the teleoperation packet parser (tests/fuzz/packet_fuzz.cpp).
# - packet_fuzz_driver: the same entry point as a plain executable fed by a deterministic
#   generator, built with the project's compiler and ASan + UBSan; always built.
# - packet_fuzz: a libFuzzer binary, built with clang++ -fsanitize=fuzzer,address,undefined
#   when clang++ is installed (Debian packages clang and libclang-rt-14-dev).
# ctest: a short run of each in the default tests, a long run of each under the label `slow`.

set(ACUS_FUZZ_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/packet_fuzz.cpp
  ${PROJECT_SOURCE_DIR}/devices/crc32.cpp
  ${PROJECT_SOURCE_DIR}/devices/teleop_packet.cpp
  ${PROJECT_SOURCE_DIR}/devices/teleop_safety.cpp
  ${PROJECT_SOURCE_DIR}/devices/teleop_slave.cpp
  ${PROJECT_SOURCE_DIR}/devices/needle_driver.cpp
  ${PROJECT_SOURCE_DIR}/devices/servo_group.cpp
  ${PROJECT_SOURCE_DIR}/devices/joint_servo.cpp
  ${PROJECT_SOURCE_DIR}/devices/datagram_transport.cpp)
set(ACUS_FUZZ_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

add_executable(packet_fuzz_driver packet_fuzz_driver.cpp ${ACUS_FUZZ_SOURCES})
target_include_directories(packet_fuzz_driver PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(packet_fuzz_driver PRIVATE Eigen3::Eigen)
target_compile_options(packet_fuzz_driver PRIVATE -fsanitize=address,undefined -fno-sanitize-recover=all -g)
target_link_options(packet_fuzz_driver PRIVATE -fsanitize=address,undefined)
acus_precompile(packet_fuzz_driver fuzz)
add_test(NAME packet_fuzz_driver_smoke
  COMMAND packet_fuzz_driver --iterations 20000 --seed 1
          ${ACUS_FUZZ_CORPUS}/command.bin ${ACUS_FUZZ_CORPUS}/feedback.bin)
add_test(NAME packet_fuzz_driver_long
  COMMAND packet_fuzz_driver --iterations 3000000 --seed 2)
set_tests_properties(packet_fuzz_driver_long PROPERTIES LABELS slow TIMEOUT 1800)

find_program(ACUS_CLANGXX NAMES clang++ clang++-14)
if(ACUS_CLANGXX)
  get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
  set(_fuzz_bin ${CMAKE_CURRENT_BINARY_DIR}/packet_fuzz)
  add_custom_command(OUTPUT ${_fuzz_bin}
    COMMAND ${ACUS_CLANGXX} -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined
            -fno-sanitize-recover=all -I${PROJECT_SOURCE_DIR} -isystem ${_eigen_inc}
            ${ACUS_FUZZ_SOURCES} -o ${_fuzz_bin}
    DEPENDS ${ACUS_FUZZ_SOURCES}
    COMMENT "Building the libFuzzer target packet_fuzz with ${ACUS_CLANGXX}"
    VERBATIM)
  add_custom_target(packet_fuzz ALL DEPENDS ${_fuzz_bin})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/corpus)
  # the first directory collects new inputs, the source corpus is only read
  add_test(NAME packet_fuzz_smoke
    COMMAND ${_fuzz_bin} -seed=1 -runs=30000 ${CMAKE_CURRENT_BINARY_DIR}/corpus ${ACUS_FUZZ_CORPUS})
  add_test(NAME packet_fuzz_long
    COMMAND ${_fuzz_bin} -seed=2 -max_total_time=300 ${CMAKE_CURRENT_BINARY_DIR}/corpus ${ACUS_FUZZ_CORPUS})
  set_tests_properties(packet_fuzz_long PROPERTIES LABELS slow TIMEOUT 600)
else()
  message(STATUS "clang++ not found: only the plain packet fuzz driver is built")
endif()

# Fuzzing of the OpenIGTLink receive path (tests/fuzz/igtl_fuzz.cpp, app/igtl_receiver.cpp),
# the same two ways; the OpenIGTLink library itself is linked uninstrumented.
set(ACUS_IGTL_FUZZ_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/igtl_fuzz.cpp
  ${PROJECT_SOURCE_DIR}/app/igtl_receiver.cpp)
set(ACUS_IGTL_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/igtl_corpus)
add_executable(igtl_fuzz_driver igtl_fuzz_driver.cpp ${ACUS_IGTL_FUZZ_SOURCES})
target_include_directories(igtl_fuzz_driver PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(igtl_fuzz_driver PRIVATE Eigen3::Eigen acus::openigtlink)
target_compile_options(igtl_fuzz_driver PRIVATE -fsanitize=address,undefined -fno-sanitize-recover=all -g)
target_link_options(igtl_fuzz_driver PRIVATE -fsanitize=address,undefined)
# the seed files are written by make_igtl_corpus.py with its own CRC-64: all 6 messages in
# them must be accepted
add_test(NAME igtl_fuzz_driver_smoke
  COMMAND igtl_fuzz_driver --iterations 20000 --seed 1
          ${ACUS_IGTL_CORPUS}/transform.bin ${ACUS_IGTL_CORPUS}/string.bin
          ${ACUS_IGTL_CORPUS}/get_trans.bin ${ACUS_IGTL_CORPUS}/stream.bin)
set_tests_properties(igtl_fuzz_driver_smoke PROPERTIES
  PASS_REGULAR_EXPRESSION "4 files, 6 messages in them.*no property violated")
add_test(NAME igtl_fuzz_driver_long COMMAND igtl_fuzz_driver --iterations 3000000 --seed 2)
set_tests_properties(igtl_fuzz_driver_long PROPERTIES LABELS slow TIMEOUT 1800)

if(ACUS_CLANGXX)
  set(_igtl_fuzz_bin ${CMAKE_CURRENT_BINARY_DIR}/igtl_fuzz)
  add_custom_command(OUTPUT ${_igtl_fuzz_bin}
    COMMAND ${ACUS_CLANGXX} -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined
            -fno-sanitize-recover=all -I${PROJECT_SOURCE_DIR} -isystem ${_eigen_inc}
            -isystem ${OpenIGTLink_INCLUDE_DIRS}
            ${ACUS_IGTL_FUZZ_SOURCES} ${ACUS_IGTL_LIBRARY} -o ${_igtl_fuzz_bin}
    DEPENDS ${ACUS_IGTL_FUZZ_SOURCES} ${PROJECT_SOURCE_DIR}/app/igtl_receiver.h
    COMMENT "Building the libFuzzer target igtl_fuzz with ${ACUS_CLANGXX}"
    VERBATIM)
  add_custom_target(igtl_fuzz ALL DEPENDS ${_igtl_fuzz_bin})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/igtl_corpus)
  add_test(NAME igtl_fuzz_smoke
    COMMAND ${_igtl_fuzz_bin} -seed=1 -runs=15000 ${CMAKE_CURRENT_BINARY_DIR}/igtl_corpus ${ACUS_IGTL_CORPUS})
  add_test(NAME igtl_fuzz_long
    COMMAND ${_igtl_fuzz_bin} -seed=2 -max_total_time=300 ${CMAKE_CURRENT_BINARY_DIR}/igtl_corpus ${ACUS_IGTL_CORPUS})
  set_tests_properties(igtl_fuzz_long PROPERTIES LABELS slow TIMEOUT 600)
endif()

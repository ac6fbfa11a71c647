# devices: simulated hardware that samples the world like real devices do. Depends on sim
# (sim/core/pose.h for the teleoperation code; snapshots for the sensors).
add_library(acus_devices
  em_tracker.cpp
  force_sensor.cpp
  needle_force_source.cpp
  crc32.cpp
  teleop_packet.cpp
  teleop_safety.cpp
  haptic_master.cpp
  joint_servo.cpp
  servo_group.cpp
  needle_driver.cpp
  raven_arm.cpp
  datagram_transport.cpp
  udp_transport.cpp
  timing_histogram.cpp
  device_loop.cpp
  teleop_master.cpp
  teleop_slave.cpp
  ct_scanner.cpp
  ct_export.cpp
  ultrasound.cpp
)
target_link_libraries(acus_devices PUBLIC acus_sim Threads::Threads)
target_link_libraries(acus_devices PRIVATE acus::gdcm)  # devices/ct_export.cpp
target_link_libraries(acus_devices PRIVATE acus::opencv)  # devices/ultrasound.cpp
acus_precompile(acus_devices library)

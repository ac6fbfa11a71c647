# Every dependency comes from a Debian 12 package installed by tools/install-deps.sh.
# Each is wrapped in an imported target named acus::<name> so modules link by name.

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)

# Eigen (header only).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# SuiteSparse 5.12 ships no CMake package: find CHOLMOD and its companions by hand,
# with OpenBLAS as the system BLAS/LAPACK (factorisation is 2-4x faster than reference BLAS).
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
set(_acus_ss_libs cholmod amd colamd camd ccolamd suitesparseconfig)
set(ACUS_SUITESPARSE_LIBRARIES "")
foreach(_lib IN LISTS _acus_ss_libs)
  find_library(ACUS_SS_${_lib} NAMES ${_lib} REQUIRED)
  list(APPEND ACUS_SUITESPARSE_LIBRARIES ${ACUS_SS_${_lib}})
endforeach()
set(BLA_VENDOR OpenBLAS)
find_package(BLAS REQUIRED)
find_package(LAPACK REQUIRED)
add_library(acus::cholmod INTERFACE IMPORTED)
target_include_directories(acus::cholmod INTERFACE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(acus::cholmod INTERFACE ${ACUS_SUITESPARSE_LIBRARIES} LAPACK::LAPACK BLAS::BLAS)

# Bullet in double precision: CMake's FindBullet module (Debian's config mode names a
# missing BulletInverseDynamics), pointed at the *-float64 libraries.
find_path(BULLET_INCLUDE_DIR btBulletCollisionCommon.h PATH_SUFFIXES bullet REQUIRED)
find_library(ACUS_BULLET_COLLISION BulletCollision-float64 REQUIRED)
find_library(ACUS_BULLET_LINEARMATH LinearMath-float64 REQUIRED)
add_library(acus::bullet INTERFACE IMPORTED)
target_include_directories(acus::bullet INTERFACE ${BULLET_INCLUDE_DIR})
target_compile_definitions(acus::bullet INTERFACE BT_USE_DOUBLE_PRECISION)
target_link_libraries(acus::bullet INTERFACE ${ACUS_BULLET_COLLISION} ${ACUS_BULLET_LINEARMATH})

# OpenCV: core, imgproc, imgcodecs only. The component -dev packages ship neither a CMake
# package nor a pkg-config file (those come with the much larger libopencv-dev), so find them.
find_path(ACUS_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
add_library(acus::opencv INTERFACE IMPORTED)
target_include_directories(acus::opencv INTERFACE ${ACUS_OPENCV_INCLUDE_DIR})
foreach(_cv core imgproc imgcodecs)
  find_library(ACUS_OPENCV_${_cv} opencv_${_cv} REQUIRED)
  target_link_libraries(acus::opencv INTERFACE ${ACUS_OPENCV_${_cv}})
endforeach()

# OpenIGTLink: the package gives no imported target; its USE_FILE rewrites global flags,
# so it is not included.
find_package(OpenIGTLink REQUIRED)
find_library(ACUS_IGTL_LIBRARY OpenIGTLink HINTS ${OpenIGTLink_LIBRARY_DIRS} REQUIRED)
add_library(acus::openigtlink INTERFACE IMPORTED)
target_include_directories(acus::openigtlink INTERFACE ${OpenIGTLink_INCLUDE_DIRS})
target_link_libraries(acus::openigtlink INTERFACE ${ACUS_IGTL_LIBRARY})

# toml++ (compiled once, in app/scenario.cpp) and CLI11 (header only).
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)

# Dear ImGui 1.86 (static library). Its OpenGL3 backend is recompiled by app/ with a custom
# loader so it works under both GLFW and OSMesa (see app/imgui_gl3_backend.cpp).
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
find_path(IMGUI_BACKEND_SOURCE_DIR imgui_impl_opengl3.cpp
  PATHS /usr/share/doc/libimgui-dev/examples/backends NO_DEFAULT_PATH REQUIRED)

# GLFW for the window, OSMesa for offscreen. OpenGL::GL is deliberately not linked: gl* must
# be resolved through the loader (render/gl_api.h), never bound to GLVND's libGL directly.
find_package(glfw3 3.3 REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)

# Tests and benchmarks.
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
# zlib: its crc32 is the independent reference for devices/crc32 in the tests.
find_package(ZLIB REQUIRED)

# GDCM (libgdcm-dev) writes and reads the simulated CT as a DICOM series. Found by hand: its
# CMake package also imports the command-line tools of libgdcm-tools and warns when they are
# not installed.
find_path(ACUS_GDCM_INCLUDE_DIR gdcmImageWriter.h PATH_SUFFIXES gdcm-3.0 REQUIRED)
add_library(acus::gdcm INTERFACE IMPORTED)
target_include_directories(acus::gdcm INTERFACE ${ACUS_GDCM_INCLUDE_DIR})
foreach(_g gdcmMSFF gdcmDSED gdcmIOD gdcmDICT gdcmCommon)
  find_library(ACUS_GDCM_${_g} ${_g} REQUIRED)
  target_link_libraries(acus::gdcm INTERFACE ${ACUS_GDCM_${_g}})
endforeach()

# PLplot (libplplot-dev) draws the PNG plots (app/plot.cpp) through its Cairo driver
# (plplot-driver-cairo, device pngcairo), which is loaded at run time: pkg-config cannot see it,
# so app/plot.cpp checks for the device before plotting.
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)
add_library(acus::plplot INTERFACE IMPORTED)
target_link_libraries(acus::plplot INTERFACE PkgConfig::PLPLOT)

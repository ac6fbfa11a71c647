# Precompiled headers (README.md, Performance): about half of the CPU time of a typical
# translation unit went into parsing the same system headers again (the standard library,
# Eigen, GoogleTest, nlohmann/json). Each multi-file target compiles them once into a .gch.
# Only Debian's system headers go in, never Acus's own: a change to an Acus header rebuilds
# what it did before, and every source still includes what it uses (a build with
# -DACUS_PCH=OFF checks that). GCC refuses an unusable .gch with a -Winvalid-pch warning.
#
# ccache does not cache a compile that uses a precompiled header unless told to
# (CCACHE_SLOPPINESS=pch_defines,time_macros): with a ccache launcher the default is OFF.
set(_acus_pch_default ON)
if(CMAKE_CXX_COMPILER_LAUNCHER MATCHES "ccache")
  set(_acus_pch_default OFF)
endif()
option(ACUS_PCH "Precompile the system headers (std, Eigen, GoogleTest, nlohmann/json) per target"
       ${_acus_pch_default})
message(STATUS "Acus: precompiled headers ${ACUS_PCH} (-DACUS_PCH=ON|OFF)")

# <iostream> is left out: it puts a static initialiser into every file that includes it.
set(ACUS_PCH_STD
  <algorithm> <array> <atomic> <chrono> <cmath> <complex> <cstdint> <cstdio> <cstdlib>
  <cstring> <deque> <filesystem> <fstream> <functional> <iomanip> <limits> <map> <memory>
  <mutex> <numeric> <optional> <random> <set> <sstream> <stdexcept> <string> <string_view>
  <thread> <tuple> <unordered_map> <utility> <variant> <vector>
  <Eigen/Core> <Eigen/Geometry> <Eigen/SparseCore>)
# One header set per kind of target, compiled once by the first target of that kind and reused
# by the others (REUSE_FROM; their flags match: -fPIC for the libraries, -fPIE and GoogleTest's
# definitions for the test executables). A .gch costs about 7 s to compile. GCC also refuses a
# .gch made with a -D the user lacks, so acus_sim (Bullet's and toml++'s definitions) has its own.
set(ACUS_PCH_library ${ACUS_PCH_STD} <Eigen/Eigenvalues> <nlohmann/json.hpp>)
set(ACUS_PCH_sim ${ACUS_PCH_library})
set(ACUS_PCH_test ${ACUS_PCH_STD} <gtest/gtest.h> <nlohmann/json.hpp>)
set(ACUS_PCH_fuzz ${ACUS_PCH_STD})  # sanitizer flags: its own

# acus_precompile(target library|sim|test|fuzz)
function(acus_precompile target kind)
  if(NOT ACUS_PCH)
    return()
  endif()
  get_property(_provider GLOBAL PROPERTY ACUS_PCH_PROVIDER_${kind})
  if(_provider)
    target_precompile_headers(${target} REUSE_FROM ${_provider})
  else()
    target_precompile_headers(${target} PRIVATE ${ACUS_PCH_${kind}})
    set_property(GLOBAL PROPERTY ACUS_PCH_PROVIDER_${kind} ${target})
  endif()
endfunction()

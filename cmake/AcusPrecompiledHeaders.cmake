# Precompiled headers (README.md, Performance), off by default: -DACUS_PCH=ON. About half of
# the CPU time of a typical translation unit goes into parsing the same system headers again
# (the standard library, Eigen, GoogleTest, nlohmann/json); with the option each multi-file
# target compiles them once into a .gch. Only Debian's system headers go in, never Acus's own, so
# every source still includes what it uses and an Acus header change rebuilds what it did.
# Why off: with it GCC 12 inlines std::string differently and gives its known false
# -Warray-bounds (a moved string or operator+, __builtin_memcpy "forming offset [32, N]") in
# app/experiment.cpp and 7 test sources (14 warnings in a clean clone in /tmp/bt-clone), and the
# build must stay warning-free.
# Under ccache it also needs CCACHE_SLOPPINESS=pch_defines,time_macros to be cached.
option(ACUS_PCH "Precompile the system headers (std, Eigen, GoogleTest, nlohmann/json) per target" OFF)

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

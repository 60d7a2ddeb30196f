cmake_minimum_required(VERSION 3.18)
project(ctcs LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# No -march=native: Eigen's alignment must match the prebuilt libpinocchio (BUILD_NOTES).

# Pinocchio's C++ library comes from the `pin` wheel (cmeel prefix). Its Boost and
# urdfdom must win over Debian's, so the cmeel prefix goes first.
find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE CTCS_CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE _cmeel_rc)
if(NOT _cmeel_rc EQUAL 0 OR NOT EXISTS "${CTCS_CMEEL_PREFIX}")
  message(FATAL_ERROR "ctcs: `python -m cmeel cmake` failed; install the `pin` wheel first")
endif()
list(PREPEND CMAKE_PREFIX_PATH "${CTCS_CMEEL_PREFIX}")

find_package(pybind11 CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(pinocchio 4 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
# proxsuite is header-only here (the tracking QP); its CMake package wants cereal,
# which the wheel does not ship, so only the include directory is looked up.
find_path(PROXSUITE_INCLUDE_DIR proxsuite/proxqp/dense/dense.hpp
          HINTS "${CTCS_CMEEL_PREFIX}/include" REQUIRED)

# Every area's sources: cpp/src/<area>/*.cpp.
file(GLOB_RECURSE CTCS_SOURCES CONFIGURE_DEPENDS cpp/src/*.cpp)
add_library(ctcs_cpp STATIC ${CTCS_SOURCES})
target_include_directories(ctcs_cpp PUBLIC cpp/include)
target_include_directories(ctcs_cpp SYSTEM PUBLIC ${PROXSUITE_INCLUDE_DIR})
target_link_libraries(ctcs_cpp PUBLIC pinocchio::pinocchio Eigen3::Eigen PkgConfig::IPOPT)
target_compile_options(ctcs_cpp PRIVATE -O3 -Wall -Wextra)
find_package(Threads REQUIRED)
target_link_libraries(ctcs_cpp PUBLIC Threads::Threads)

file(GLOB CTCS_BINDING_SOURCES CONFIGURE_DEPENDS cpp/bindings/*.cpp)
pybind11_add_module(_core MODULE ${CTCS_BINDING_SOURCES})
target_link_libraries(_core PRIVATE ctcs_cpp)
target_compile_options(_core PRIVATE -O3)
# Installed as site-packages/ctcs/_core*.so; Pinocchio and its Boost live in
# site-packages/cmeel.prefix/lib, next to it.
set_target_properties(_core PROPERTIES
  INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib"
  BUILD_WITH_INSTALL_RPATH ON)
install(TARGETS _core LIBRARY DESTINATION ctcs)
# Robot, scene and task files ship inside the package (ctcs/configs); an editable install
# reads them from the source tree instead (python/ctcs/paths.py).
install(DIRECTORY configs/ DESTINATION ctcs/configs)

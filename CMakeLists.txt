# The compiled kernel layer of daejnea (src/daejnea/_kernels): one nanobind module, daejnea._kernels._core.
cmake_minimum_required(VERSION 3.15...3.30)
project(${SKBUILD_PROJECT_NAME} LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(nanobind CONFIG REQUIRED)

set(KERNELS src/daejnea/_kernels)
nanobind_add_module(_core NB_STATIC
  ${KERNELS}/core.cpp)
target_compile_features(_core PRIVATE cxx_std_17)
# IEEE arithmetic (no -ffast-math): the kernels must agree with Pinocchio to round-off.
target_compile_options(_core PRIVATE -O2 -Wall -Wextra)
install(TARGETS _core LIBRARY DESTINATION daejnea/_kernels)

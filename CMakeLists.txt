# The compiled kernel layer of daejnea (src/daejnea/_kernels): the nanobind module daejnea._kernels._core (and,
# on x86-64, _core_avx2), with its type stub.
cmake_minimum_required(VERSION 3.15...3.30)
project(${SKBUILD_PROJECT_NAME} LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(nanobind CONFIG REQUIRED)
# Eigen's headers (linalg.hpp) from cmeel-eigen, a build requirement: its prefix is the cmeel.prefix folder
# beside the cmeel package of the build environment.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
          "import cmeel, os; print(os.path.join(os.path.dirname(os.path.dirname(cmeel.__file__)), 'cmeel.prefix'))"
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(Eigen3 3.4 CONFIG REQUIRED HINTS "${CMEEL_PREFIX}")
# Eigen's vectorized loops start where the data is aligned, which varies from one allocation to the next:
# scalar loops keep every result bit-identical from run to run and process to process.
set(KERNEL_DEFINITIONS EIGEN_DONT_VECTORIZE)

set(KERNELS src/daejnea/_kernels)
# IEEE arithmetic (no -ffast-math): the kernels must agree with Pinocchio to round-off.
set(KERNEL_FLAGS -O3 -Wall -Wextra)

nanobind_add_module(_core NB_STATIC ${KERNELS}/core.cpp)
target_compile_features(_core PRIVATE cxx_std_17)
target_compile_options(_core PRIVATE ${KERNEL_FLAGS})
target_link_libraries(_core PRIVATE Eigen3::Eigen)
target_compile_definitions(_core PRIVATE ${KERNEL_DEFINITIONS})
install(TARGETS _core LIBRARY DESTINATION daejnea/_kernels)

# Its type stubs (nanobind's stub generator, run on the built module), installed beside it so that the
# package's py.typed covers the kernels. The AVX2 build below is the same source: the same stub.
nanobind_add_stub(_core_stub MODULE _core OUTPUT _core.pyi PYTHON_PATH $<TARGET_FILE_DIR:_core> DEPENDS _core)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi DESTINATION daejnea/_kernels)

# On x86-64 a second build of the same source for CPUs with AVX2 and FMA (x86-64-v3), about 15% faster;
# daejnea._kernels imports it when the CPU has them (DAEJNEA_KERNELS=baseline forces _core).
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=x86-64-v3 HAVE_X86_64_V3)
if(HAVE_X86_64_V3 AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  nanobind_add_module(_core_avx2 NB_STATIC ${KERNELS}/core.cpp)
  target_compile_features(_core_avx2 PRIVATE cxx_std_17)
  target_compile_options(_core_avx2 PRIVATE ${KERNEL_FLAGS} -march=x86-64-v3)
  target_link_libraries(_core_avx2 PRIVATE Eigen3::Eigen)
  target_compile_definitions(_core_avx2 PRIVATE DAEJNEA_MODULE=_core_avx2 ${KERNEL_DEFINITIONS})
  install(TARGETS _core_avx2 LIBRARY DESTINATION daejnea/_kernels)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi DESTINATION daejnea/_kernels RENAME _core_avx2.pyi)
endif()

# A pinocchio.Model read in place (pinocchio_model.cpp: the validated cache of packed models), from the
# headers and boost::python of the Pinocchio wheel, a build requirement (under the same cmeel prefix).
# Built with the baseline instruction set, as that wheel is; without Pinocchio's headers it is skipped and
# daejnea._kernels falls back on Pinocchio's own Model comparison.
set(BOOST_PYTHON_NAME boost_python${Python_VERSION_MAJOR}${Python_VERSION_MINOR})
find_library(BOOST_PYTHON_LIBRARY NAMES ${BOOST_PYTHON_NAME} HINTS "${CMEEL_PREFIX}/lib" NO_DEFAULT_PATH)
if(EXISTS "${CMEEL_PREFIX}/include/pinocchio/multibody.hpp" AND BOOST_PYTHON_LIBRARY)
  nanobind_add_module(_pinocchio NB_STATIC ${KERNELS}/pinocchio_model.cpp)
  target_compile_features(_pinocchio PRIVATE cxx_std_17)
  target_compile_options(_pinocchio PRIVATE -O2 -Wall)
  target_include_directories(_pinocchio PRIVATE "${CMEEL_PREFIX}/include")
  # the definitions Pinocchio's own CMake target exports for its headers
  target_compile_definitions(_pinocchio PRIVATE BOOST_MPL_LIMIT_LIST_SIZE=30 BOOST_MPL_LIMIT_VECTOR_SIZE=30
                             BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS BOOST_FUSION_INVOKE_MAX_ARITY=12)
  target_link_libraries(_pinocchio PRIVATE Eigen3::Eigen ${BOOST_PYTHON_LIBRARY})
  # boost::python is the one Pinocchio's module loads first (the same soname); installed, beside it
  set_target_properties(_pinocchio PROPERTIES INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib")
  install(TARGETS _pinocchio LIBRARY DESTINATION daejnea/_kernels)
else()
  message(STATUS "Pinocchio's headers or ${BOOST_PYTHON_NAME} not under ${CMEEL_PREFIX}: _pinocchio not built")
endif()

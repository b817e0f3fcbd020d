# The qpkin C++17 datagram client: the lockstep tick over UDP or a Unix datagram socket.
#
#   cmake -S clients/cpp -B build/cpp -DCMAKE_BUILD_TYPE=Release && cmake --build build/cpp -j2
#
# Needs the system protobuf (Debian: libprotobuf-dev protobuf-compiler). The messages are
# generated from qpkin/proto/qpkin/v1/controller.proto, the same file the Python service uses.
cmake_minimum_required(VERSION 3.16)
project(qpkin_client VERSION 0.1 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Protobuf REQUIRED)

set(QPKIN_PROTO_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../../qpkin/proto" CACHE PATH
    "directory holding qpkin/v1/controller.proto")
set(PROTO_FILE "${QPKIN_PROTO_ROOT}/qpkin/v1/controller.proto")
set(GEN_DIR "${CMAKE_CURRENT_BINARY_DIR}/generated")
file(MAKE_DIRECTORY "${GEN_DIR}")
add_custom_command(
  OUTPUT "${GEN_DIR}/qpkin/v1/controller.pb.cc" "${GEN_DIR}/qpkin/v1/controller.pb.h"
  COMMAND ${Protobuf_PROTOC_EXECUTABLE} -I "${QPKIN_PROTO_ROOT}" --cpp_out "${GEN_DIR}" "${PROTO_FILE}"
  DEPENDS "${PROTO_FILE}"
  COMMENT "protoc: qpkin/v1/controller.proto (messages only)")

add_library(qpkin_client
  src/client.cpp
  "${GEN_DIR}/qpkin/v1/controller.pb.cc")
target_include_directories(qpkin_client PUBLIC
  "${CMAKE_CURRENT_SOURCE_DIR}/include" "${GEN_DIR}" ${Protobuf_INCLUDE_DIRS})
target_link_libraries(qpkin_client PUBLIC ${Protobuf_LIBRARIES})
target_compile_options(qpkin_client PRIVATE -Wall -Wextra -Wpedantic)

add_executable(qpkin_driver examples/driver.cpp)
target_link_libraries(qpkin_driver PRIVATE qpkin_client)
target_compile_options(qpkin_driver PRIVATE -Wall -Wextra -Wpedantic)

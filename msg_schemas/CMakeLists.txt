cmake_minimum_required(VERSION 3.22)
project(bpo_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(service_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)

# ROS 2 wheels from PyPI export the Python and NumPy include directories of the machine
# they were built on (/opt/python/cp311-cp311/...). CMake refuses imported targets that
# name directories which do not exist, so point those entries at this interpreter's
# directories. On a regular ROS install every directory exists and nothing changes.
get_property(_bpo_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
set(_bpo_python_include "")
foreach(_target IN LISTS _bpo_imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_fixed "")
  set(_changed FALSE)
  foreach(_dir IN LISTS _dirs)
    if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
      list(APPEND _fixed "${_dir}")
      continue()
    endif()
    if(NOT _bpo_python_include)
      find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
      set(_bpo_python_include TRUE)
    endif()
    set(_changed TRUE)
    if(_dir MATCHES "numpy/(_core|core)/include$")
      list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
    elseif(_dir MATCHES "include/python3\\.[0-9]+$")
      list(APPEND _fixed ${Python3_INCLUDE_DIRS})
    else()
      message(STATUS "bpo_interfaces: dropping missing include directory ${_dir} of ${_target}")
    endif()
  endforeach()
  if(_changed)
    list(REMOVE_DUPLICATES _fixed)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SurfaceDisc.msg"
  "msg/BasePlacement.msg"
  "msg/PlacementPlan.msg"
  "msg/StageTiming.msg"
  "msg/PlacementExecution.msg"
  "srv/ComputeBasePlacements.srv"
  "action/PlanBasePlacements.action"
  "action/ExecuteBasePlacements.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

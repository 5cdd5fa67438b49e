# Nav2's NavigateToPose action alone (see package.xml and NOTICE), built into the venv by
# tools/build_nav2_msgs.py with the rosidl generators of the PyPI ROS wheels.
cmake_minimum_required(VERSION 3.21)
project(nav2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

# The wheels' exported targets (<pkg>__rosidl_generator_py) name the Python and numpy
# include directories of the machine that built them: point those at this interpreter's.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_fixed)
  foreach(_dir IN LISTS _dirs)
    if(NOT EXISTS "${_dir}" AND _dir MATCHES "/include/python3\\.[0-9]+$")
      list(APPEND _fixed ${Python3_INCLUDE_DIRS})
    elseif(NOT EXISTS "${_dir}" AND _dir MATCHES "/numpy/(_core/)?include$")
      list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
    else()
      list(APPEND _fixed "${_dir}")
    endif()
  endforeach()
  if(NOT _fixed STREQUAL _dirs)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.8)
project(pneumatic_arc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RigSample.msg"
  "msg/RigTruth.msg"
  "msg/ChannelEstimate.msg"
  "msg/PressureEstimates.msg"
  "msg/ReferencePreview.msg"
  "msg/ValveCommand.msg"
  "msg/ArcState.msg"
  "msg/PidState.msg"
  "msg/MotionArcState.msg"
  "msg/MotionPidState.msg"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.8)
project(needle_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VelocityEstimate.msg"
  "msg/FrictionEstimate.msg"
  "msg/CuttingForce.msg"
  "msg/InsertionTruth.msg"
  "msg/InsertionStatus.msg"
  "msg/TissueEstimate.msg"
  "action/Insert.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

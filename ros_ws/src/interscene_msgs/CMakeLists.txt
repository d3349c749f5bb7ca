cmake_minimum_required(VERSION 3.8)
project(interscene_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CharacterState.msg"
  "msg/PDTargets.msg"
  "msg/InstructionStep.msg"
  "msg/Instruction.msg"
  "msg/SchedulerStatus.msg"
  "msg/SceneObject.msg"
  "msg/SceneDescription.msg"
  "msg/SimStatus.msg"
  "msg/PlanStepResult.msg"
  "msg/PolicyGoal.msg"
  "msg/StepGrant.msg"
  "srv/ResetSim.srv"
  "srv/StepSim.srv"
  "srv/PlanPath.srv"
  "action/ExecuteInstruction.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs nav_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

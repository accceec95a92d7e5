"""Launch the balance_ros node suite on a real ROS 2 Jazzy install.

    ros2 launch balance_ros balance.launch.py                      # sagittal model, simulator in lockstep
    ros2 launch balance_ros balance.launch.py model:=lateral       # the lateral model (config/lateral.yaml)
    ros2 launch balance_ros balance.launch.py bag:=<push bag dir>  # also replay a push bag
    ros2 launch balance_ros balance.launch.py simulator:=false     # drive your own robot

Every node reads share/balance_ros/config/<model>.yaml (override with params_file:=...).
This file is for launch_ros only; balance_ros code and tests never import it.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """The six nodes; the player only when a bag is given."""
    model = LaunchConfiguration("model")
    params = LaunchConfiguration("params_file")
    bag = LaunchConfiguration("bag")
    record = LaunchConfiguration("record")
    common = [params, {"use_sim_time": True}]
    return LaunchDescription([
        DeclareLaunchArgument("model", default_value="sagittal",
                              description="model: sagittal or lateral (config/<model>.yaml is its parameter file)"),
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare("balance_ros"), "config",
                                                PythonExpression(["'", model, "' + '.yaml'"])]),
            description="node parameters (the /**: ros__parameters: format)"),
        DeclareLaunchArgument("simulator", default_value="true", description="start the Pinocchio simulator"),
        DeclareLaunchArgument("bag", default_value="", description="push bag to replay (empty: none)"),
        DeclareLaunchArgument("record", default_value="out/run_bag", description="run bag directory"),
        Node(package="balance_ros", executable="simulator", parameters=common,
             condition=IfCondition(LaunchConfiguration("simulator"))),
        Node(package="balance_ros", executable="push_estimator", parameters=common),
        Node(package="balance_ros", executable="gain_scheduler", parameters=common),
        Node(package="balance_ros", executable="torque_controller", parameters=common),
        Node(package="balance_ros", executable="recorder", parameters=[*common, {"output": record}]),
        Node(package="balance_ros", executable="push_player", parameters=[*common, {"bag": bag}],
             condition=IfCondition(PythonExpression(["'", bag, "' != ''"]))),
    ])

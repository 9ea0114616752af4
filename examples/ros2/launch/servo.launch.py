"""Launch detservo's servo node: ``ros2 launch detservo_bringup servo.launch.py
model:=/path/to/ssdlite-rcll.onnx``.

Runs ``detservo ros2`` (pip install 'detservo[ros2]' in the Python that ``detservo``
resolves to). ``transport:=rclpy`` (default) makes it an rclpy node of this graph, on
any RMW; ``transport:=dds`` speaks Cyclone DDS directly, and the graph must then run on
rmw_cyclonedds_cpp in the same ROS_DOMAIN_ID.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    args = [
        DeclareLaunchArgument("model", description="exported .onnx, or 'external'"),
        DeclareLaunchArgument("robot", default_value="robotino"),
        DeclareLaunchArgument(
            "config",
            default_value=PathJoinSubstitution(
                [FindPackageShare("detservo_bringup"), "config", "robotino.yaml"]
            ),
        ),
        DeclareLaunchArgument("transport", default_value="rclpy"),
        DeclareLaunchArgument(
            "domain", default_value=EnvironmentVariable("ROS_DOMAIN_ID", default_value="0")
        ),
    ]
    node = ExecuteProcess(
        cmd=[
            "detservo",
            "ros2",
            "--model",
            LaunchConfiguration("model"),
            "--robot",
            LaunchConfiguration("robot"),
            "--config",
            LaunchConfiguration("config"),
            "--transport",
            LaunchConfiguration("transport"),
            "--domain",
            LaunchConfiguration("domain"),
        ],
        output="screen",
    )
    return LaunchDescription([*args, node])

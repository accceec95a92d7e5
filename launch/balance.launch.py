"""
Launch the balance_ros node suite on a real ROS 2 Jazzy install.

::

    ros2 launch balance_ros balance.launch.py                      # sagittal, lockstep simulator
    ros2 launch balance_ros balance.launch.py model:=lateral       # the lateral model
    ros2 launch balance_ros balance.launch.py bag:=<push bag dir>  # also replay a push bag
    ros2 launch balance_ros balance.launch.py record:=<bag dir>    # where the recorder writes
    ros2 launch balance_ros balance.launch.py simulator:=false     # drive your own robot

Arguments, each of which takes effect whatever the parameter file says:

* ``model``: ``sagittal``, ``lateral`` or ``3d``; the ``model`` parameter of the simulator,
  estimator, scheduler and controller (``config/models/<model>.yaml``) and the default
  ``params_file``.
  A ``params_file`` of another model makes the nodes stop, naming the ``joints`` parameter.
* ``params_file``: every node's parameters (``share/balance_ros/config/<model>.yaml``; the
  ``/**: ros__parameters:`` format with one section per node).
* ``simulator``: ``true`` starts the Pinocchio simulator.
* ``bag``: a push bag for the push player (its ``bag`` parameter); empty: no player.  With a
  bag the simulator waits for the player (its ``min_push_publishers`` 1), so that the player's
  first request does not go to a simulator not yet matched to it.
* ``record``: the recorder's bag directory (its ``output`` parameter).

Precedence: a parameter file's node section (``recorder: ros__parameters:``) beats every ``/**``
entry whatever the order, and launch_ros writes a node's parameter dict as a ``/**`` file unless
the node's name and namespace are both given.  So every node here is named (``name``, and
``namespace=""``, which keeps an enclosing namespace): launch_ros writes its dict under the node's
full name (``/recorder``), and that file, passed after ``params_file``, beats the parameter file's
section.  test/test_launch.py starts nodes with exactly the arguments launch_ros makes of this
file and checks the effective values.  This file is for launch_ros only; balance_ros code and
tests never import it.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def _node(executable: str, overrides: dict, condition: IfCondition | None = None) -> Node:
    """
    Return a balance_ros node named after its executable.

    The parameter file, then ``overrides`` (with use_sim_time), which launch_ros writes under the
    node's full name so that they win.
    """
    return Node(
        package='balance_ros', executable=executable, name=executable, namespace='',
        parameters=[LaunchConfiguration('params_file'), {'use_sim_time': True,
                                                         **overrides}], condition=condition)


def generate_launch_description() -> LaunchDescription:
    """
    Return the six nodes; the simulator unless simulator:=false.

    The player only when a bag is given.
    """
    robot = {
        'model':
        ParameterValue(['config/models/', LaunchConfiguration('model'), '.yaml'], value_type=str)
    }
    with_bag = PythonExpression(["'", LaunchConfiguration('bag'), "' != ''"])
    return LaunchDescription([
        DeclareLaunchArgument(
            'model', default_value='sagittal',
            description='model: sagittal, lateral or 3d (config/models/<model>.yaml; '
            'config/<model>.yaml is its parameter file)'),
        DeclareLaunchArgument(
            'params_file', default_value=[
                FindPackageShare('balance_ros'), '/config/',
                LaunchConfiguration('model'), '.yaml'
            ],
            description='node parameters (the /**: ros__parameters: format with node sections)'),
        DeclareLaunchArgument('simulator', default_value='true',
                              description='start the Pinocchio simulator'),
        DeclareLaunchArgument('bag', default_value='',
                              description='push bag to replay (empty: none)'),
        DeclareLaunchArgument('record', default_value='out/run_bag',
                              description='run bag directory'),
        _node('simulator', {
            **robot, 'min_push_publishers':
            ParameterValue(PythonExpression(['int(', with_bag, ')']), value_type=int)
        }, IfCondition(LaunchConfiguration('simulator'))),
        _node('push_estimator', robot),
        _node('gain_scheduler', robot),
        _node('torque_controller', robot),
        _node('recorder',
              {'output': ParameterValue(LaunchConfiguration('record'), value_type=str)}),
        _node('push_player', {'bag': ParameterValue(LaunchConfiguration('bag'), value_type=str)},
              IfCondition(with_bag)),
    ])

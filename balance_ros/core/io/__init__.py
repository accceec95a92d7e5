"""Input and output: message packing, rosbag2 bags, run recording and analysis."""  # noqa: A005
# A005 (package name "io" as the stdlib's): the name is balance_ros.core.io, always imported
# by that full name, so it shadows nothing; renaming it would rename the API.

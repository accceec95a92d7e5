"""Input and output: message packing, rosbag2 bags, run recording and analysis."""

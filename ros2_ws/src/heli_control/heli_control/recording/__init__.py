"""heli_control.recording: rosbag2 MCAP bags (format, writing, reading, repair), a run rebuilt
from recorded samples, and the analysis and figures made from bags."""

"""heli_control.recording: rosbag2 MCAP bags (format, writing, reading, repair), a run rebuilt
from recorded samples, the analysis and figures made from bags, and a campaign's files and
figure."""

"""The one adapter between bags and numpy: writing raw CDR with rosbags, reading to arrays."""

"""MCAP logs as rosbag2 writes them: definitions (msgdefs), writer, reader (with recovery)."""

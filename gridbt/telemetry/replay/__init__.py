"""Watching a recorded run: the trace read back, an HTML page, an animated GIF."""

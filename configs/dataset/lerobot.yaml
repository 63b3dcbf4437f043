# The LeRobot v3.0 export (stage export): one frame per 0.25 s window.
repo_id: local/uam-wholebody  # the hub id when published (uam-publish: python -m pipeline.cli.publish)
target_windows: null  # at most this many: whole episodes in order; null: every kept episode
fps: 4  # = 1 / 0.25 s
vcodec: libsvtav1  # AV1 through PyAV (LeRobot's default); h264 also works

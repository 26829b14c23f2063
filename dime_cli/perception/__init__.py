"""Perception: frame sources and the hand-keypoint model.

- ``sources``: :class:`~dime_cli.perception.sources.FrameSource` and ``open_source`` (webcam, video, images,
  landmark files, ``demo``); ``landmark_files``: the ``.npy`` / JSONL / Holistic formats.
- ``hand_tracker``: :class:`~dime_cli.perception.hand_tracker.MediaPipeHandTracker`, MediaPipe's hand landmarker
  on OpenCV DNN (``palm`` and ``roi`` hold its detector and crop geometry); ``model``: the ``KeypointModel`` ABC.
- ``assets``: finding (or downloading) the hand-landmarker model bundle; ``timing``: per-stage profiles.
"""

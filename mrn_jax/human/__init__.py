"""Human labelling: a web page that shows query pairs and logs the labels.

Independent of the trainer: the trainer opens a session, adds each pair as
its videos are rendered, and waits for the labels; ``mrn-label`` serves a run
directory's stored pairs offline.
"""

from mrn_jax.human.labels import (LABEL_VALUES, DuplicateLabel, LabelLog,
                                      LabelLogError, log_path,
                                      pair_video_paths)
from mrn_jax.human.server import LabelServer

__all__ = ["LABEL_VALUES", "DuplicateLabel", "LabelLog", "LabelLogError",
           "LabelServer", "log_path", "pair_video_paths"]

import os

from sb3_contrastive import envs  # noqa: F401  (registers the package's gymnasium envs)
from sb3_contrastive.common.buffers import EpisodicGoalBuffer
from sb3_contrastive.crl import ContrastiveRL
from sb3_contrastive.gcbc import GCBC

# Read version from file
version_file = os.path.join(os.path.dirname(__file__), "version.txt")
with open(version_file) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = ["GCBC", "ContrastiveRL", "EpisodicGoalBuffer"]

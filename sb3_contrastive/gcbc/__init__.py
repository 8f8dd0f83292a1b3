from sb3_contrastive.gcbc.gcbc import GCBC
from sb3_contrastive.gcbc.policies import GCBCPolicy, MultiInputPolicy

__all__ = ["GCBC", "GCBCPolicy", "MultiInputPolicy"]

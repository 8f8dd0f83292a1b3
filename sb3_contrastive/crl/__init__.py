from sb3_contrastive.crl.crl import PAPER_CODE, PAPER_TABLE_2, ContrastiveRL
from sb3_contrastive.crl.policies import ContrastivePolicy, MultiInputPolicy

__all__ = ["PAPER_CODE", "PAPER_TABLE_2", "ContrastivePolicy", "ContrastiveRL", "MultiInputPolicy"]

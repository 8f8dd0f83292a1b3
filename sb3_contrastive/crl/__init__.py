from sb3_contrastive.crl.crl import ContrastiveRL
from sb3_contrastive.crl.policies import ContrastivePolicy, MultiInputPolicy

__all__ = ["ContrastivePolicy", "ContrastiveRL", "MultiInputPolicy"]

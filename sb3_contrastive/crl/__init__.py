from sb3_contrastive.crl.crl import ContrastiveRL
from sb3_contrastive.crl.losses import CRITIC_LOSSES
from sb3_contrastive.crl.policies import ContrastivePolicy, MultiInputPolicy
from sb3_contrastive.crl.presets import GCBC, JAXGCRL, PAPER_CODE, PAPER_TABLE_2, STABLE_CRL, TD_INFONCE, with_preset

__all__ = [
    "CRITIC_LOSSES",
    "GCBC",
    "JAXGCRL",
    "PAPER_CODE",
    "PAPER_TABLE_2",
    "STABLE_CRL",
    "TD_INFONCE",
    "ContrastivePolicy",
    "ContrastiveRL",
    "MultiInputPolicy",
    "with_preset",
]

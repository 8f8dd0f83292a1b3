from sb3_contrastive.crl.crl import GCBC, JAXGCRL, PAPER_CODE, PAPER_TABLE_2, STABLE_CRL, TD_INFONCE, ContrastiveRL
from sb3_contrastive.crl.policies import ContrastivePolicy, MultiInputPolicy

__all__ = [
    "GCBC",
    "JAXGCRL",
    "PAPER_CODE",
    "PAPER_TABLE_2",
    "STABLE_CRL",
    "TD_INFONCE",
    "ContrastivePolicy",
    "ContrastiveRL",
    "MultiInputPolicy",
]

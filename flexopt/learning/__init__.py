"""The learning half of flexopt: the online DP-means model of the explored space (paper §4.2,
Algorithms 1-2), Gaussian mixture regression along the body (Appendix A, eqs. 13-16) and the
tracking LQR along the arc length (§4.3, eqs. 3-9)."""
from .dpmeans import OnlineGMM
from .initial import initial_mixture, initial_model
from .gmr import GMRModel, gmr
from .lqr import LQRResult, lqr_batch, lqr_track

__all__ = ["OnlineGMM", "initial_mixture", "initial_model", "GMRModel", "gmr", "LQRResult",
           "lqr_batch", "lqr_track"]

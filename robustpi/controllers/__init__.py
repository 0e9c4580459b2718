"""Controller blocks (``control.NonlinearIOSystem`` factories)."""

from .robust_pi import robust_pi

__all__ = ["robust_pi"]

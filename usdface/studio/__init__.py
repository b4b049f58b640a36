"""The studio: the VisemeTrack editor in the browser, with a real-time face and the dialogue.

``Studio(shot).start()`` serves one shot on a local port and returns its URL
(with the access token); :func:`serve` does the same in the foreground, as
``usdface studio`` does. Every change is an override in ``edits.usda``,
made through :class:`~usdface.usd.edits.ShotEditor`.
"""

from .server import Studio, serve
from .session import ShotSession

__all__ = ["ShotSession", "Studio", "serve"]

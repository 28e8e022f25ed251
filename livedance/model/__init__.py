"""The dance model: network, compiled step, rig, pose channels, checkpoints and the ``Dancer``.

Importing this package is cheap (no torch, no numba): the command line reads ``DEFAULT_MODEL``
from here; the heavy modules load when they are imported themselves.
"""

from __future__ import annotations

from pathlib import Path

DETERMINISTIC_MODEL: Path = Path(__file__).resolve().parents[2] / "models" / "lstm-sa-dwm23.pt"
"""The deterministic LSTM-SA (the paper's model; models/README.md)."""
SAMPLING_MODEL: Path = DETERMINISTIC_MODEL.with_name("lstm-sa-sampling-dwm23.pt")
"""The sampling LSTM-SA (``make train``; models/README.md): it samples its dance, hears the
song's genre and rhythm, rests in silence and keeps its feet on the floor."""
DEFAULT_MODEL: Path = SAMPLING_MODEL
"""What every command uses without ``--model``."""

"""Type stub of the compiled Viterbi frame loop (``_viterbi.c``)."""

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

def viterbi(
    sources: npt.NDArray[np.int64],
    log_probs: npt.NDArray[np.float64],
    bounds: npt.NDArray[np.int64],
    initial: npt.NDArray[np.float64],
    final: npt.NDArray[np.float64],
    frames: int,
    beam: float,
    forward: bool,
    reach: int,
    fetch: Callable[[int, int, int], tuple[npt.NDArray[np.float32], int, int]],
    path: npt.NDArray[np.int64],
) -> float: ...

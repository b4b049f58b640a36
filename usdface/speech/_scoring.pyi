"""Type stub of the compiled acoustic scoring loops (``_scoring.c``)."""

import numpy as np
import numpy.typing as npt

def exp_below_peak(values: npt.NDArray[np.float32], peaks: npt.NDArray[np.float32]) -> None: ...
def mix(
    terms: npt.NDArray[np.float32],
    senone_books: npt.NDArray[np.int32],
    senone_rows: npt.NDArray[np.int32],
    weights: npt.NDArray[np.float32],
    out: npt.NDArray[np.float32],
    accumulate: bool,
) -> None: ...

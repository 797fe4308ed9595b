"""The native half of mmae (python/src/lib.rs): each function takes the command line the CLI would be
given, parsed by the CLI's own definitions. Bytes are little-endian float64, row-major. `progress`: a
callable taking each progress report (a dict: what, done, total, unit, elapsed_s, finished, line) in place
of the stderr lines."""
from typing import Any, Callable, Dict, List, Optional, Tuple

__version__: str

Progress = Optional[Callable[[Dict[str, Any]], Any]]

def read(argv: List[str], progress: Progress = None) -> Tuple[bytes, bytes, str]:
    """`identify PATH [input options]`: the times [s] (n float64), the rates [rad/s] (n x 3 float64) and
    the source's description."""

import numpy as np
import numpy.typing as npt

# a float64 numpy array (any strides), copied by the engine while it holds the GIL
Array = npt.NDArray[np.float64]

def run(
    argv: List[str],
    gyro: Array,
    t: Optional[Array] = None,
    truth: Optional[Array] = None,
    measured: Optional[Array] = None,
    progress: Progress = None,
) -> Tuple[str, str]:
    """`identify`, `allan` or `attitude` on the rates `gyro` (n x 3) at times `t` (n; or `--dt`), with the
    truth and measured attitude (n x 4, w x y z, NaN rows where none; attitude only): summary.json's text,
    the table."""

def run_file(argv: List[str], progress: Progress = None) -> Tuple[str, str]:
    """`identify`, `allan` or `attitude` on the file its command line names, or `fleet`: summary.json's text, the table."""

def run_writing(argv: List[str], progress: Progress = None) -> None:
    """`simulate --out FILE ...` or `bench --out DIR ...`: writes their files, prints their tables."""

def fleet_plan(argv: List[str]) -> List[Tuple[str, str]]:
    """`fleet`'s options checked and its folder prepared: the recordings not done yet, as (path, id)."""

def fleet_unit(argv: List[str], path: str, id: str) -> Tuple[str, str]:
    """One recording identified here (a cluster's worker): its unit record and summary.json's text ("" if it failed)."""

def fleet_store(argv: List[str], unit: str, summary: str, file: str) -> None:
    """A `fleet_unit` result stored in the fleet's folder, its rows named `file`."""

def fleet_assemble(argv: List[str], identified: int, seconds: float) -> Tuple[str, str]:
    """The fleet's folder assembled from its stored recordings: summary.json's text, the table."""

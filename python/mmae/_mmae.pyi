"""The native half of mmae (python/src/lib.rs): each function takes the command line the CLI would be
given, parsed by the CLI's own definitions. Bytes are little-endian float64, row-major."""
from typing import List, Optional, Tuple

__version__: str

def read(argv: List[str]) -> Tuple[bytes, bytes, str]:
    """`identify PATH [input options]`: the times [s] (n float64), the rates [rad/s] (n x 3 float64) and
    the source's description."""

def run(argv: List[str], gyro: bytes, t: Optional[bytes] = None) -> Tuple[str, str]:
    """`identify` or `allan` on the rates `gyro` at times `t` (or `--dt`): summary.json's text, the table."""

def run_file(argv: List[str]) -> Tuple[str, str]:
    """`identify`, `allan` or `attitude` on the file its command line names: summary.json's text, the table."""

def run_writing(argv: List[str]) -> None:
    """`simulate --out FILE ...` or `bench --out DIR ...`: writes their files, prints their tables."""

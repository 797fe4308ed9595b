"""docs/python_example.py runs top to bottom (a bag read, identified, its Allan deviation against
allantools', a Kalibr export): its printed comparison with allantools stays within 1e-9."""
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_the_example_runs(tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("allantools")
    out = subprocess.run([sys.executable, str(ROOT / "docs" / "python_example.py"), "", str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    diffs = [float(x) for x in re.findall(r"largest difference ([0-9.e+-]+)", out.stdout)]
    assert len(diffs) == 3 and max(diffs) < 1e-9, out.stdout
    assert (tmp_path / "allan_vs_allantools.png").stat().st_size > 10_000
    assert "gyroscope_noise_density" in (tmp_path / "identify" / "kalibr.yaml").read_text()

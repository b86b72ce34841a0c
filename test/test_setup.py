"""scripts/setup's choice of interpreter, as a shell that sourced scripts/env.bash has it."""

import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def _which_python(path: str, **extra) -> str:
    """Return the interpreter ``scripts/setup --which-python`` names with this PATH."""
    environment = {key: value for key, value in os.environ.items() if key != 'BPO_PYTHON'}
    environment.update(PATH=path, **extra)
    result = subprocess.run(['bash', str(ROOT / 'scripts' / 'setup'), '--which-python'],
                            capture_output=True, text=True, env=environment, timeout=60,
                            check=True)
    return result.stdout.strip()


def test_a_python_inside_a_venv_first_on_path_is_not_the_one_setup_builds_on(tmp_path):
    # A venv's python first on PATH, as this checkout's own .venv is in a shell that sourced
    # scripts/env.bash: setup deletes .venv before making it again, so it must build on
    # the base interpreter (it used the venv's, and failed with exit 127 and no .venv).
    venv = tmp_path / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], check=True,
                   timeout=120)
    path = f'{venv / "bin"}{os.pathsep}{os.environ["PATH"]}'
    chosen = _which_python(path)
    assert not Path(chosen).resolve().is_relative_to(venv.resolve()), chosen
    assert not chosen.startswith(str(venv)), chosen
    version = subprocess.run([chosen, '-c', 'import sys; print(sys.version_info[:2])'],
                             capture_output=True, text=True, check=True).stdout.strip()
    assert version == '(3, 11)'
    # BPO_PYTHON naming the venv's python: its base too.
    assert not _which_python(path, BPO_PYTHON=str(venv / 'bin' / 'python')).startswith(
        str(venv))

"""The install is the project: the wheel, installed with its ``mujoco`` and ``node`` extras into a
fresh virtual environment, runs a short lap on each plant from a folder outside the checkout,
with the shipped models found as package data, and ``pushpy serve`` (the ``pushpy-node`` wheel
the ``node`` extra pulls in) drives ``pushpy robot-sim``; a missing optional package fails with
the extra's name.

The wheel test builds both wheels with ``maturin build --release`` (the cargo target directory
of ``make test`` makes that a relink) and installs from PyPI into the new environment (pip's
cache makes that quick after ``make test`` has run once), the node's wheel found beside the
package's. ``PUSHPY_WHEEL=<path>`` (and ``PUSHPY_NODE_WHEEL=<path>``) test wheels built already
instead."""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import venv
from pathlib import Path

import pytest

import pushpy
from pushpy import cli, laps

# One worker computes the module's fixture once (`make test` runs `--dist loadgroup`).
pytestmark = pytest.mark.xdist_group("install")

ROOT = Path(__file__).resolve().parents[1]
MISSING = "pip install 'pushpy[mujoco]'"


def _run(cmd: list[str | Path], *, timeout: float, **kw) -> subprocess.CompletedProcess[str]:
    """Runs ``cmd``; a failure shows its output."""
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))} exited {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], Path]:
    """``(bin folder, environment, working folder)`` of a fresh venv holding ``pushpy[mujoco]``."""
    tmp = tmp_path_factory.mktemp("install")
    wheels = tmp / "wheels"
    wheels.mkdir()
    maturin = shutil.which("maturin", path=str(Path(sys.executable).parent)) or shutil.which("maturin")
    if os.environ.get("PUSHPY_WHEEL"):  # a wheel built already (e.g. by CI), tested as it is
        wheel = Path(os.environ["PUSHPY_WHEEL"])
    else:
        assert maturin is not None, "maturin is in the test extra (make test installs it)"
        _run([maturin, "build", "--release", "--quiet", "-i", sys.executable, "-o", wheels], cwd=ROOT, timeout=1200)
        (wheel,) = wheels.glob("pushpy-*.whl")
    if os.environ.get("PUSHPY_NODE_WHEEL"):
        shutil.copy(os.environ["PUSHPY_NODE_WHEEL"], wheels)
    else:
        assert maturin is not None, "maturin is in the test extra (make test installs it)"
        node = ["build", "--release", "--quiet", "-m", ROOT / "crates/pushnode/Cargo.toml", "-o", wheels]
        _run([maturin, *node], cwd=ROOT, timeout=1200)
    assert list(wheels.glob("pushpy_node-*.whl")), "the node's wheel was not built"
    env_dir = tmp / "venv"
    venv.create(env_dir, with_pip=True, clear=True)
    bin_dir = env_dir / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(VIRTUAL_ENV=str(env_dir), PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}", PYTHONNOUSERSITE="1")
    pip = [bin_dir / "python", "-m", "pip", "install", "-q", "--no-compile", "--find-links", wheels]
    _run([*pip, f"{wheel}[mujoco,node]"], env=env, timeout=1200)
    work = tmp / "elsewhere"
    work.mkdir()
    return bin_dir, env, work


def test_the_wheel_holds_the_package_and_its_models(installed):
    bin_dir, env, work = installed
    code = "import pushpy, pushpy.shipped as s; print(pushpy.__file__); print(s.MODELS_DIR)"
    out = _run([bin_dir / "python", "-c", code], env=env, cwd=work, timeout=60).stdout.split()
    site = Path(out[0]).resolve().parent
    assert ROOT not in site.parents, f"pushpy was imported from the checkout ({site}), not the installed wheel"
    models = Path(out[1])
    assert models.parent == site
    for stem in ("point", "line", "point-disk", "point-tee-face0", "point-tee-face3"):
        assert (models / f"{stem}.safetensors").is_file(), f"{stem}.safetensors is not package data"


@pytest.mark.parametrize("plant", ["builtin", "mujoco"])
def test_an_installed_lap_on_each_plant(installed, plant):
    bin_dir, env, work = installed
    out = work / f"run-{plant}"
    cmd = [bin_dir / "pushpy", "laps", "--laps", "0.1", "--plant", plant, "--quiet", "--no-mcap", "--out", out]
    _run(cmd, env=env, cwd=work, timeout=300)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["controller"] == "learned"
    assert Path(doc["config"]["model"]).name == "point.safetensors"
    m = doc["metrics"]
    assert m["steps"] > 0
    for k in ("position_error_mean_m", "position_error_max_m", "final_position_error_m"):
        assert math.isfinite(m[k]), k
    # From the 20 mm start offset (and, on MuJoCo, a 2 cm approach) the error shrinks.
    assert m["final_position_error_m"] < 0.01
    assert m["fallback_safe_stop"] == 0
    assert (out / "track.png").is_file()


def test_the_node_extra_pins_the_node_of_this_version():
    text = (ROOT / "pyproject.toml").read_text()
    assert f'node = ["pushpy-node=={pushpy.__version__}"' in text, "bump the node extra's pin with the version"


def test_the_installed_node_serves_robot_sim(installed):
    """``pushpy serve`` finds the ``pushpy-node`` the extra installed (on the venv's PATH, no
    checkout) and drives ``pushpy robot-sim`` for a second over loopback."""
    bin_dir, env, work = installed
    node = shutil.which("pushpy-node", path=str(bin_dir))
    assert node is not None and Path(node).parent == bin_dir, "pushpy-node is not in the venv"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = work / "serve"
    serve = [bin_dir / "pushpy", "serve", "--listen", f"tcp/127.0.0.1:{port}", "--rate", "50", "--duration", "1",
             "--summary", out / "node.json"]  # fmt: skip
    sim = [bin_dir / "pushpy", "robot-sim", "--endpoint", f"tcp/127.0.0.1:{port}", "--duration", "1.5",
           "--command-timeout", "0.06", "--out", out / "rs"]  # fmt: skip
    out.mkdir()
    node_p = subprocess.Popen([str(c) for c in serve], env=env, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _run(sim, env=env, cwd=work, timeout=120)
        node_out, node_err = node_p.communicate(timeout=60)
    finally:
        if node_p.poll() is None:
            node_p.kill()
            node_p.communicate()
    assert node_p.returncode == 0, node_err.decode()[-2000:]
    s = json.loads((out / "node.json").read_text())
    assert s["rate"] == 50 and s["steps"] >= 40 and s["phases"]["contact"] > 0, s
    track = json.loads((out / "rs" / "robot_sim.json").read_text())["tracking"]
    # robot-sim starts 20 mm off the track: within the second the node has started to close it.
    assert track["rows"] > 20 and track["last_lap"]["mean_m"] < 0.9 * track["whole_run"]["max_m"], track


def test_an_installed_missing_extra_names_it(installed, tmp_path):
    bin_dir, env, work = installed
    p = subprocess.run([str(bin_dir / "pushpy"), "train", "--data", str(tmp_path), "--out", str(tmp_path / "m")],
                       capture_output=True, text=True, env=env, cwd=work, timeout=120)  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert "pip install 'pushpy[train]'" in p.stderr
    assert "Traceback" not in p.stderr


# ---------------------------------------------------------------------------------------
# Missing optional packages, in this environment (the module is hidden from the import)


@pytest.fixture
def no_mujoco(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # "import mujoco" raises ImportError


def test_a_missing_mujoco_names_the_extra_before_the_run(no_mujoco, tmp_path):
    cfg = laps.LapsConfig(plant="mujoco", controller="fom", duration=0.5, out=str(tmp_path / "out"), progress=False)
    with pytest.raises(pushpy.MissingExtraError, match=MISSING.replace("[", r"\[").replace("]", r"\]")):
        laps.resolve(cfg)
    assert not (tmp_path / "out").exists()


def test_a_missing_mujoco_is_a_clean_cli_error(no_mujoco, tmp_path, capsys):
    argv = ["laps", "--plant", "mujoco", "--controller", "fom", "--duration", "0.5", "--quiet", "--out", str(tmp_path)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "the 'mujoco' extra" in err and MISSING in err


def test_the_plant_itself_names_the_extra(no_mujoco):
    from pushpy import mujoco_plant

    with pytest.raises(pushpy.MissingExtraError, match="mujoco"):
        mujoco_plant.MujocoPlant("point", (0, 0, 0), (0, 0, 0))


def test_a_broken_install_is_not_reported_as_a_missing_extra(monkeypatch):
    from pushpy._extras import require

    def broken(name, *a, **k):
        raise ModuleNotFoundError("No module named 'glfw'", name="glfw")

    monkeypatch.setattr("importlib.import_module", broken)
    with pytest.raises(ModuleNotFoundError, match="glfw"):
        require("mujoco", "mujoco", "the MuJoCo plant")


def test_the_default_model_is_package_data_and_an_explicit_one_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no models/ folder here
    r = laps.resolve(laps.LapsConfig(duration=0.1, progress=False))
    assert Path(r.model) == Path(pushpy.__file__).parent / "models" / "point.safetensors"
    assert Path(r.model).is_file()
    with pytest.raises(FileNotFoundError, match="elsewhere.safetensors"):
        laps.resolve(laps.LapsConfig(duration=0.1, model="elsewhere.safetensors"))

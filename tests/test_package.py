"""The installed package: a wheel built from the checkout holds every module and works outside the repository.

The wheel is built (``pip wheel``), its file list checked against the source tree, then installed into a
temporary folder (without dependencies, which this environment has) and used from a working directory outside
the checkout, with the checkout off ``sys.path``: ``make_env``, a training iteration, an evaluation of a copied
checkpoint and the USD export. Anything the code opens at run time that is not in the wheel fails here.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("uav_warp", "tasks", "rl")
SCRIPTS = ("uav-warp-train", "uav-warp-play", "uav-warp-pick", "uav-warp-tables", "uav-warp-benchmark",
           "uav-warp-export-usd", "uav-warp-soak", "uav-warp-export-policy", "uav-warp-robustness")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    build = tmp_path_factory.mktemp("build_src")
    src = build / "src"  # a copy without build artefacts of other runs
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv*", "logs", "*.egg-info", "build",
                                                             "__pycache__", ".warp_cache", ".pytest_cache"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)], check=True)
    (path,) = out.glob("uav_warp-*.whl")
    return path


def test_the_wheel_holds_every_module_and_the_console_scripts(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {str(p.relative_to(ROOT)) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    assert sources and sources <= names, sorted(sources - names)
    assert not any(n.startswith(("tools/", "tests/", "checkpoints/")) for n in names)
    (ep,) = [n for n in names if n.endswith("entry_points.txt")]
    text = zipfile.ZipFile(wheel).read(ep).decode()
    assert all(f"{s} = rl.cli." in text for s in SCRIPTS), text


SCRIPT = r"""
import json, os, sys
site, ckpt = sys.argv[1], sys.argv[2]
assert not any(os.path.isdir(os.path.join(p, "tools")) and os.path.isdir(os.path.join(p, "tasks")) for p in sys.path
               if p and os.path.isdir(p)), sys.path
import torch, tasks, rl, uav_warp
for m in (tasks, rl, uav_warp):
    assert m.__file__.startswith(site), m.__file__
from tasks import make_env
env = make_env("flicker_0.3_rates", num_envs=2, device="cpu", seed=0, quadrotor={"mass": 2.2})
for _ in range(3):
    obs, rew, done, extras = env.step(torch.zeros(2, 4))
assert obs["policy"].shape == (2, 13) and torch.isfinite(rew).all()
from rl.cli import export_usd, play, train
assert train.main(["--num_envs", "8", "--max_iterations", "1", "--episode_length_s", "0.2", "--device", "cpu",
                   "--bc", "iterations=1", "steps_per_iteration=4", "--eval_trials", "2", "--log_dir", "run"]) == 0
assert os.path.isfile("run/policy_best.pt") and os.path.isfile("run/summary.json")  # the default recipe's pick
assert play.main(["--checkpoint", "run", "--trials", "2", "--device", "cpu", "--quiet"])["scenarios"]["mdp"]
assert os.path.isfile("run/play/play.json")
result = play.main(["--checkpoint", ckpt, "--trials", "2", "--seed", "1", "--device", "cpu", "--episode_length_s",
                    "0.3", "--out", "eval", "--quiet", "--usd", "eval/roll.usda", "--usd_envs", "1"])
assert result["scenarios"]["mdp"]["trials"] == 2
assert os.path.isfile("eval/play.json") and os.path.isfile("eval/roll.usda")
paths = export_usd.main(["--out", "usd"])
assert all(os.path.isfile(p) for p in paths.values())
print("OUTSIDE-OK")
"""


@pytest.mark.slow
def test_the_installed_wheel_works_outside_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-compile", "--target", str(site),
                    str(wheel)], check=True)
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "checkpoints" / "rpo_mdp.pt", work / "policy.pt")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(site), "policy.pt"], cwd=work, env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0 and "OUTSIDE-OK" in out.stdout, out.stdout[-3000:] + out.stderr[-3000:]


def _declared_version() -> str:
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]


def test_one_version_string(monkeypatch):
    import importlib.metadata

    import uav_warp

    installed, declared = importlib.metadata.version("uav-warp"), _declared_version()
    assert uav_warp.__version__ == installed == declared, "pyproject.toml changed since the install: pip install -e ."

    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)  # a checkout that was never installed
    assert uav_warp._version() == _declared_version()

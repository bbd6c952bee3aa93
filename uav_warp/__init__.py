"""uav-warp: GPU-parallel quadrotor landing on a moving ground vehicle, on Newton and Warp."""

from .params import GRAVITY, HuskyParams, QuadrotorParams, default_husky, default_quadrotor

__all__ = ["GRAVITY", "HuskyParams", "QuadrotorParams", "__version__", "default_husky", "default_quadrotor"]


def _version() -> str:
    """The version of the installed ``uav-warp`` distribution; in a checkout that is not installed, the one
    ``pyproject.toml`` declares."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("uav-warp")
    except PackageNotFoundError:
        from pathlib import Path

        try:
            import tomllib
        except ModuleNotFoundError:  # Python 3.10
            import tomli as tomllib
        pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
        return tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]["version"]


def __getattr__(name: str):
    if name == "__version__":  # looked up on first use: importing the package reads no metadata
        globals()["__version__"] = _version()
        return globals()["__version__"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

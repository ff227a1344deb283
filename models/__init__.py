"""Machine data files (TOML) shipped with hydrocosim; installed as ``hydrocosim_models``."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent


def model_path(name: str) -> Path:
    """Path of a shipped model file, e.g. ``model_path("jib_crane")``."""
    path = MODELS_DIR / (name if name.endswith(".toml") else name + ".toml")
    if not path.is_file():
        known = sorted(p.stem for p in MODELS_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no shipped model {name!r}; shipped models: {', '.join(known) or 'none'}")
    return path

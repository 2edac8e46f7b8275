"""Build dist/CollisionEstimator.fmu (and the other FMUs), validate them, print their paths.

Usage: ``python build_fmu.py [NAME ...] [--dest DIR]``; works from a checkout with
or without the project installed.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

from dobguard.build import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())

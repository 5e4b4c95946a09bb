"""Build build/fmus/Engine.fmu and build/fmus/Vehicle.fmu (same as `hdtc build`); see harness/fmu_build.py."""
import sys

from harness.fmu_build import main

if __name__ == "__main__":
    sys.exit(main())

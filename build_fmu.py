"""Build build/fmus/Engine.fmu and Vehicle.fmu: the same as `hdtc build` (harness/fmu/build.py)."""
import sys

from hdtc.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))

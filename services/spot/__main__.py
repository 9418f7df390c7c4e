"""``python -m thermalsim.services.spot --service spot-<room>``: one room's SPOT agent process."""
import sys

from thermalsim.runtime.shell import serve

if __name__ == "__main__":
    sys.exit(serve("spot"))

"""``python -m thermalsim.services.logger --service NAME ...``: one ThermalSim service process."""
import sys

from thermalsim.runtime.shell import serve

if __name__ == "__main__":
    sys.exit(serve(default_service="logger"))

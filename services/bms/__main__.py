"""``python -m thermalsim.services.bms``: the BMS adapter service process."""
import sys

from thermalsim.runtime.shell import serve

if __name__ == "__main__":
    sys.exit(serve(default_service="bms"))

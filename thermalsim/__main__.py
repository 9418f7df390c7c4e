import sys

from thermalsim.cli import main

sys.exit(main())

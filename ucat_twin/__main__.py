import sys

from ucat_twin.app.cli import main

sys.exit(main())

import sys

from handplan.cli import main

sys.exit(main())

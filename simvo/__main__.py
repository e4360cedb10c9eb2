import sys

from simvo.cli import main

sys.exit(main())

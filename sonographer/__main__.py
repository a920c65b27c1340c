import sys

from sonographer.cli import main

sys.exit(main())

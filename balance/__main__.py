import sys

from balance.cli import main

sys.exit(main())

import sys

from dime_cli.cli import main

sys.exit(main())

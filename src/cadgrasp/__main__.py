import sys

from cadgrasp.cli.main import main

sys.exit(main())

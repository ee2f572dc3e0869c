import sys

from fallguard.cli import main

sys.exit(main())

import sys
from vaultopt.cli import main

sys.exit(main())

import sys

from seasar.cli import main

sys.exit(main())

import sys

from evaluate.bench import main

sys.exit(main())

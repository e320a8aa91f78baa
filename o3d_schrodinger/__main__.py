import sys

from o3d_schrodinger.cli.main import main

sys.exit(main())

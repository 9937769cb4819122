import sys

from uavbs_des.cli import main

sys.exit(main())

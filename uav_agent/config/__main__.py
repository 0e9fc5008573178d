"""``python -m uav_agent.config [ROOT]``: regenerate scenarios/defaults.yaml and the field
reference in docs/scenarios.md from the schema (ROOT: the repository, default ".")."""

import sys

from uav_agent.config.render import main

sys.exit(main(sys.argv[1:]))

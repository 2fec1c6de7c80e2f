"""``python -m fva_blender.cli`` is the ``fva`` command."""
from fva_blender.cli import main

main()

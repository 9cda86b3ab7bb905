"""``python -m cwstab.cli``: the same as the ``cwstab`` console script."""

from cwstab.cli import main

main()

"""`python -m hilma` is the `hilma` command."""

from hilma.cli import main

main()
